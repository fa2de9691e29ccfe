//! Database access: ingest of runs ([`ingest`]), the read queries behind the API ([`api`]) and
//! behind the pages ([`pages`]).

pub mod api;
pub mod ingest;
pub mod pages;

use glperf_shared::Machine;

/// The server's view of a GPU, derived from the GL strings of a run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GpuIdentity {
    pub name: String,
    pub slug: String,
    pub vendor: String,
    pub software: bool,
    pub driver_version: Option<String>,
}

/// Canonical GPU identity of a run's machine.
pub fn gpu_identity(machine: &Machine) -> GpuIdentity {
    let renderer = machine.gl_renderer.trim();
    // Until the shared GPU-identity table lands: drop `/PCIe/SSE2`-style suffixes and the
    // parenthesised driver details Mesa appends.
    let name = renderer
        .split('/')
        .next()
        .unwrap_or(renderer)
        .split(" (")
        .next()
        .unwrap_or(renderer)
        .trim()
        .to_owned();
    let name = if name.is_empty() {
        "unknown".to_owned()
    } else {
        name
    };
    let mut slug = String::new();
    for c in name.chars() {
        if c.is_ascii_alphanumeric() {
            slug.push(c.to_ascii_lowercase());
        } else if !slug.ends_with('-') && !slug.is_empty() {
            slug.push('-');
        }
    }
    let slug = slug.trim_end_matches('-').to_owned();
    let lower = name.to_ascii_lowercase();
    GpuIdentity {
        software: ["llvmpipe", "softpipe", "swrast", "lavapipe"]
            .iter()
            .any(|s| lower.contains(s)),
        vendor: machine.gl_vendor.trim().to_owned(),
        slug: if slug.is_empty() {
            "unknown".to_owned()
        } else {
            slug
        },
        name,
        driver_version: None,
    }
}
