//! Database access: ingest of runs ([`ingest`]), the read queries behind the API ([`api`]) and
//! behind the pages ([`pages`]).

pub mod api;
pub mod ingest;
pub mod pages;

use glperf_shared::Machine;

pub use glperf_shared::gpu::GpuIdentity;

/// Canonical GPU identity of a run's machine: the grouping key of runs and summaries. The raw
/// GL strings are stored with each run as well.
pub fn gpu_identity(machine: &Machine) -> GpuIdentity {
    glperf_shared::gpu::identify(
        &machine.gl_vendor,
        &machine.gl_renderer,
        &machine.gl_version,
    )
}
