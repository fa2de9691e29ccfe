//! Canonical GPU identity from the three GL strings, so that runs of one GPU are grouped under one
//! name and URL slug whichever driver generation reported it.
//!
//! GL strings mix the hardware name with driver details: NVIDIA appends `/PCIe/SSE2`, Mesa
//! appends `(radeonsi, navi21, LLVM 15.0.7, DRM 3.49, 6.1.0)` or `(KBL GT2)` and prefixes
//! `Mesa`/`Mesa DRI`/`Gallium 0.4 on`, trademarks come as `(R)`/`(TM)`, and old NVIDIA drivers
//! omit the `NVIDIA` in `GeForce GTX 480`. [`identify`] strips all of that.
//!
//! Translation layers (zink on Vulkan, virgl in a VM, D3D12 on WSL) keep the host GPU's name with
//! the layer appended, e.g. `NVIDIA GeForce RTX 3080 (zink)`: the same silicon behind a layer
//! performs differently, so its results must not be mixed with the native driver's.
//!
//! The raw strings are always stored as well; this is only the grouping key.

use serde::{Deserialize, Serialize};

/// Longest slug, in characters.
pub const MAX_SLUG: usize = 80;

/// What [`identify`] makes of a machine's GL strings.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct GpuIdentity {
    /// Human-readable canonical name, e.g. `NVIDIA GeForce GTX 480`. Never empty.
    pub name: String,
    /// URL slug of [`GpuIdentity::name`]: `[a-z0-9-]`, no leading, trailing or double dashes,
    /// at most [`MAX_SLUG`] characters, never empty.
    pub slug: String,
    /// Hardware vendor (`NVIDIA`, `AMD`, `Intel`, `Apple`, ...; `Mesa` for Mesa's software
    /// renderers), or the trimmed `GL_VENDOR` when unknown.
    pub vendor: String,
    /// Driver stack: `NVIDIA`, `AMD`, `Intel`, `Apple` for vendor drivers; the Mesa driver
    /// (`radeonsi`, `iris`, `crocus`, `i965`, `nouveau`, `llvmpipe`, `zink`, ...) or `Mesa` when
    /// it cannot be told.
    pub driver: String,
    /// Driver version parsed from `GL_VERSION` (`535.183.01`, Mesa `23.2.1`), when present.
    pub driver_version: Option<String>,
    /// A CPU renderer (llvmpipe, softpipe, WARP, ...): its numbers say nothing about a GPU.
    pub software: bool,
}

/// Canonical identity of the GPU behind the GL strings. Total: any input gives a usable identity.
pub fn identify(gl_vendor: &str, gl_renderer: &str, gl_version: &str) -> GpuIdentity {
    let raw = collapse_ws(gl_renderer);
    let mesa = contains_word(gl_version, "Mesa");
    let driver_version = driver_version(gl_version);

    let (name, vendor, driver, software) = match layer(&raw) {
        Some((layer_name, inner)) => {
            let inner = identify(gl_vendor, inner, gl_version);
            (
                format!("{} ({layer_name})", inner.name),
                inner.vendor,
                layer_name.to_ascii_lowercase(),
                inner.software,
            )
        }
        None if raw.eq_ignore_ascii_case("virgl") => (
            raw.clone(),
            fallback_vendor(gl_vendor),
            "virgl".to_owned(),
            false,
        ),
        None => {
            let name = clean_name(&raw);
            let lower = name.to_ascii_lowercase();
            let software = is_software(&lower);
            let vendor = vendor_of(&lower)
                .or_else(|| vendor_of(&gl_vendor.to_ascii_lowercase()))
                .map_or_else(|| fallback_vendor(gl_vendor), str::to_owned);
            let name = with_vendor_prefix(name, &vendor);
            let driver = driver_of(&raw, &name, &vendor, gl_vendor, mesa, software);
            (name, vendor, driver, software)
        }
    };
    let name = if name.is_empty() {
        if raw.is_empty() {
            "Unknown GPU".to_owned()
        } else {
            raw
        }
    } else {
        name
    };
    GpuIdentity {
        slug: slug(&name),
        name,
        vendor,
        driver,
        driver_version,
        software,
    }
}

/// Identity of the renderer a run measured: [`identify`] of its GL strings, and for a software
/// renderer the CPU it ran on as well, e.g. `llvmpipe · AMD EPYC 7B13 · 2 threads`.
///
/// For a CPU renderer the CPU *is* the hardware: llvmpipe on a 2-thread VM and on a 96-core
/// server differ by more than most GPUs do, so they must never share a median. The model and the
/// thread count come from the agent's `machine.cpu` and `machine.cpu_cores` (the threads it may
/// use, `available_parallelism`).
pub fn identify_machine(machine: &crate::Machine) -> GpuIdentity {
    let mut id = identify(
        &machine.gl_vendor,
        &machine.gl_renderer,
        &machine.gl_version,
    );
    if id.software {
        let threads = machine.cpu_cores;
        let unit = if threads == 1 { "thread" } else { "threads" };
        id.name = format!(
            "{} · {} · {threads} {unit}",
            id.name,
            cpu_label(&machine.cpu)
        );
        id.slug = slug(&id.name);
    }
    id
}

/// A CPU model as `/proc/cpuinfo` gives it, without trademarks and the `64-Core Processor` tail:
/// `AMD EPYC 7B13 64-Core Processor` → `AMD EPYC 7B13`.
pub fn cpu_label(cpu: &str) -> String {
    let s = drop_trademarks(cpu);
    let mut words: Vec<&str> = s.split_whitespace().collect();
    if words
        .last()
        .is_some_and(|w| w.eq_ignore_ascii_case("processor"))
    {
        words.pop();
        if words.last().is_some_and(|w| {
            w.to_ascii_lowercase()
                .strip_suffix("-core")
                .is_some_and(|n| !n.is_empty() && n.chars().all(|c| c.is_ascii_digit()))
        }) {
            words.pop();
        }
    }
    if words.is_empty() {
        "unknown CPU".to_owned()
    } else {
        words.join(" ")
    }
}

/// URL slug of a name: lowercase ASCII letters and digits, runs of anything else as one dash,
/// at most [`MAX_SLUG`] characters, `unknown` when nothing is left.
pub fn slug(name: &str) -> String {
    let mut out = String::with_capacity(name.len());
    for c in name.chars() {
        if c.is_ascii_alphanumeric() {
            out.push(c.to_ascii_lowercase());
        } else if !out.is_empty() && !out.ends_with('-') {
            out.push('-');
        }
    }
    out.truncate(MAX_SLUG);
    let trimmed = out.trim_end_matches('-');
    if trimmed.is_empty() {
        "unknown".to_owned()
    } else {
        trimmed.to_owned()
    }
}

/// A translation layer around another renderer string: `zink Vulkan 1.3(inner)`,
/// `zink (inner)`, `virgl (inner)`, `D3D12 (inner)`. Returns the layer's display name and the
/// inner renderer.
fn layer(raw: &str) -> Option<(&'static str, &str)> {
    let lower = raw.to_ascii_lowercase();
    let name = if lower.starts_with("zink") {
        "zink"
    } else if lower.starts_with("virgl") {
        "virgl"
    } else if lower.starts_with("d3d12") {
        "D3D12"
    } else {
        return None;
    };
    let open = raw.find('(')?;
    let inner = raw[open + 1..].trim_end();
    let inner = inner.strip_suffix(')').unwrap_or(inner).trim();
    (!inner.is_empty()).then_some((name, inner))
}

/// The hardware name from a (non-layer) renderer string.
fn clean_name(raw: &str) -> String {
    let mut s = drop_trademarks(raw);
    // Prefixes Mesa put in front of the hardware name over the years.
    for prefix in ["Mesa DRI ", "Mesa "] {
        if let Some(rest) = strip_prefix_ci(&s, prefix) {
            let rest_lower = rest.to_ascii_lowercase();
            // `Mesa Offscreen` and `Mesa X11` are renderer names, not prefixes.
            if !rest.is_empty() && rest_lower != "offscreen" && rest_lower != "x11" {
                s = rest.to_owned();
            }
            break;
        }
    }
    if let Some(rest) = strip_gallium_prefix(&s) {
        s = rest.to_owned();
    }
    // VMware's virtual GPU: `SVGA3D; build: RELEASE;  LLVM;`.
    if s.to_ascii_uppercase().starts_with("SVGA3D") {
        return "VMware SVGA3D".to_owned();
    }
    // Trailing driver details in parentheses, possibly nested: `(radeonsi, navi21, ...)`,
    // `(KBL GT2)`, `(LLVM 15.0.6, 256 bits)`.
    let mut s = s.trim().to_owned();
    while s.ends_with(')') {
        match matching_open(&s) {
            Some(0) | None => break,
            Some(open) => s = s[..open].trim_end().to_owned(),
        }
    }
    // NVIDIA's `/PCIe/SSE2`, `/AGP/SSE2`, `/PCI/SSE2/3DNOW!`.
    if let Some(slash) = s.find('/') {
        s = s[..slash].trim_end().to_owned();
    }
    collapse_ws(&s)
}

/// Byte index of the `(` that matches the final `)` of `s`.
fn matching_open(s: &str) -> Option<usize> {
    let mut depth = 0usize;
    for (i, c) in s.char_indices().rev() {
        match c {
            ')' => depth += 1,
            '(' => {
                depth = depth.checked_sub(1)?;
                if depth == 0 {
                    return Some(i);
                }
            }
            _ => {}
        }
    }
    None
}

fn strip_gallium_prefix(s: &str) -> Option<&str> {
    // `Gallium 0.4 on NVE7`
    let rest = strip_prefix_ci(s, "Gallium ")?;
    let on = rest.find(" on ")?;
    rest[..on]
        .chars()
        .all(|c| c.is_ascii_digit() || c == '.')
        .then(|| rest[on + 4..].trim_start())
}

fn drop_trademarks(s: &str) -> String {
    let mut out = s.to_owned();
    for mark in ["(R)", "(r)", "(TM)", "(tm)", "(Tm)", "®", "™"] {
        out = out.replace(mark, " ");
    }
    collapse_ws(&out)
}

fn collapse_ws(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn strip_prefix_ci<'a>(s: &'a str, prefix: &str) -> Option<&'a str> {
    let head = s.get(..prefix.len())?;
    head.eq_ignore_ascii_case(prefix)
        .then(|| &s[prefix.len()..])
}

fn contains_word(haystack: &str, word: &str) -> bool {
    haystack.split_whitespace().any(|w| w == word)
}

/// True for names of CPU renderers.
fn is_software(lower_name: &str) -> bool {
    const SOFTWARE: [&str; 10] = [
        "llvmpipe",
        "softpipe",
        "swrast",
        "software rasterizer",
        "lavapipe",
        "mesa offscreen",
        "mesa x11",
        "gdi generic",
        "microsoft basic render driver",
        "swiftshader",
    ];
    SOFTWARE.iter().any(|s| lower_name.contains(s)) || lower_name == "apple software renderer"
}

/// Hardware vendor from a lower-cased renderer name or vendor string.
fn vendor_of(lower: &str) -> Option<&'static str> {
    let words: Vec<&str> = lower
        .split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|w| !w.is_empty())
        .collect();
    let has = |w: &str| words.contains(&w);
    let nouveau_chip = words.len() == 1
        && words[0].len() >= 3
        && words[0].starts_with("nv")
        && words[0][2..].chars().all(|c| c.is_ascii_hexdigit());
    let vendor = if has("microsoft") || has("gdi") {
        "Microsoft"
    } else if has("swiftshader") || has("google") {
        "Google"
    } else if is_software(lower) || has("mesa") {
        "Mesa"
    } else if has("nvidia")
        || has("geforce")
        || has("quadro")
        || has("tesla")
        || has("titan")
        || has("nouveau")
        || nouveau_chip
    {
        "NVIDIA"
    } else if has("amd") || has("ati") || has("radeon") || has("firepro") || has("firegl") {
        "AMD"
    } else if has("intel") {
        "Intel"
    } else if has("apple") {
        "Apple"
    } else if has("svga3d") || has("vmware") {
        "VMware"
    } else if words.iter().any(|w| w.starts_with("mali")) || has("arm") {
        "ARM"
    } else if has("adreno") || has("qualcomm") || has("freedreno") {
        "Qualcomm"
    } else if has("powervr") || has("imagination") {
        "Imagination"
    } else {
        return None;
    };
    Some(vendor)
}

fn fallback_vendor(gl_vendor: &str) -> String {
    let v = collapse_ws(gl_vendor);
    if v.is_empty() {
        "unknown".to_owned()
    } else {
        v
    }
}

/// Old NVIDIA drivers say `GeForce GTX 480`, newer ones `NVIDIA GeForce GTX 480`; some AMD
/// drivers say `Radeon RX 480`. One GPU, one name: the vendor prefix is added where missing.
fn with_vendor_prefix(name: String, vendor: &str) -> String {
    let first = name
        .split_whitespace()
        .next()
        .unwrap_or("")
        .to_ascii_lowercase();
    let nvidia_brand = ["geforce", "quadro", "tesla", "titan", "nvs"].contains(&first.as_str())
        || (first.starts_with("nv") && first[2..].chars().all(|c| c.is_ascii_hexdigit()));
    if vendor == "NVIDIA" && nvidia_brand && first.len() > 2 {
        format!("NVIDIA {name}")
    } else if vendor == "AMD" && first == "radeon" {
        format!("AMD {name}")
    } else {
        name
    }
}

/// Which driver stack produced the strings.
fn driver_of(
    raw: &str,
    name: &str,
    vendor: &str,
    gl_vendor: &str,
    mesa: bool,
    software: bool,
) -> String {
    let lower_raw = raw.to_ascii_lowercase();
    if software {
        for sw in ["llvmpipe", "softpipe", "swrast", "lavapipe", "swiftshader"] {
            if lower_raw.contains(sw) {
                return sw.to_owned();
            }
        }
    }
    if name == "VMware SVGA3D" {
        return "svga".to_owned();
    }
    let driver = if mesa {
        if gl_vendor.to_ascii_lowercase().contains("nouveau") || vendor == "NVIDIA" {
            "nouveau"
        } else if lower_raw.contains("radeonsi") || lower_raw.contains("drm 3.") {
            // radeonsi is the only Mesa GL driver on the amdgpu kernel driver (DRM 3.x).
            "radeonsi"
        } else if vendor == "Intel" {
            intel_mesa_driver(&lower_raw)
        } else {
            "Mesa"
        }
    } else {
        match vendor {
            "NVIDIA" => "NVIDIA",
            "AMD" => "AMD",
            "Intel" => "Intel",
            "Apple" => "Apple",
            "Microsoft" => "Microsoft",
            _ => return fallback_vendor(gl_vendor),
        }
    };
    driver.to_owned()
}

/// i965 named itself `Mesa DRI Intel(R) ...`; its successors `Mesa Intel(R) ... (CODE GTn)`,
/// crocus for generations 4–7 and iris from generation 8 on.
fn intel_mesa_driver(lower_raw: &str) -> &'static str {
    if lower_raw.starts_with("mesa dri") {
        return "i965";
    }
    // Mesa's short codenames of the chips crocus drives.
    const CROCUS: [&str; 7] = ["(ilk", "(snb", "(ivb", "(hsw", "(byt", "(ctg", "(elk"];
    if CROCUS.iter().any(|c| lower_raw.contains(c)) {
        "crocus"
    } else {
        "iris"
    }
}

/// Driver version from `GL_VERSION`: `4.6.0 NVIDIA 535.183.01`, `... Mesa 23.2.1-1~bpo12`,
/// AMD's `... Compatibility Profile Context 21.30.44.01`, Intel's `4.6.0 - Build 31.0.101.2111`,
/// macOS's `4.1 INTEL-16.1.11` and `4.1 Metal - 76.3`.
fn driver_version(gl_version: &str) -> Option<String> {
    let tokens: Vec<&str> = gl_version.split_whitespace().collect();
    let after = |marker: &str| -> Option<String> {
        let i = tokens.iter().position(|t| *t == marker)?;
        let next = tokens.get(i + 1)?;
        let next = if *next == "-" {
            tokens.get(i + 2)?
        } else {
            next
        };
        version_prefix(next)
    };
    after("NVIDIA")
        .or_else(|| after("Mesa"))
        .or_else(|| after("Context"))
        .or_else(|| after("Build"))
        .or_else(|| after("Metal"))
        .or_else(|| {
            tokens
                .iter()
                .find_map(|t| t.strip_prefix("INTEL-"))
                .and_then(version_prefix)
        })
}

/// Orders driver versions as releases follow each other: numerically, component by component
/// (`9.0` < `22.3.6` < `23.1.10` < `24.0`); a version that is a prefix of another comes first.
pub fn cmp_versions(a: &str, b: &str) -> std::cmp::Ordering {
    let parts = |v: &str| -> Vec<u64> {
        v.split('.')
            .map(|p| p.parse::<u64>().unwrap_or(u64::MAX))
            .collect()
    };
    parts(a).cmp(&parts(b)).then_with(|| a.cmp(b))
}

/// True for a driver version as [`identify`] parses them from `GL_VERSION`: digits in
/// dot-separated groups, e.g. `23.1.9` or `550.54.14`.
pub fn is_version(v: &str) -> bool {
    !v.is_empty()
        && v.len() <= 40
        && v.split('.')
            .all(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()))
}

/// The leading `digits(.digits)*` of a token, e.g. `23.2.1` of `23.2.1-1~bpo12+rc2`.
fn version_prefix(token: &str) -> Option<String> {
    let end = token
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(token.len());
    let v = token[..end].trim_end_matches('.');
    (v.starts_with(|c: char| c.is_ascii_digit())).then(|| v.to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Row {
        vendor: &'static str,
        renderer: &'static str,
        version: &'static str,
        name: &'static str,
        slug: &'static str,
        gpu_vendor: &'static str,
        driver: &'static str,
        driver_version: Option<&'static str>,
        software: bool,
    }

    #[rustfmt::skip]
    const ROWS: &[Row] = &[
        // NVIDIA proprietary.
        Row { vendor: "NVIDIA Corporation", renderer: "NVIDIA GeForce GTX 480/PCIe/SSE2", version: "4.6.0 NVIDIA 390.157",
              name: "NVIDIA GeForce GTX 480", slug: "nvidia-geforce-gtx-480", gpu_vendor: "NVIDIA", driver: "NVIDIA", driver_version: Some("390.157"), software: false },
        Row { vendor: "NVIDIA Corporation", renderer: "GeForce GTX 480/PCIe/SSE2", version: "4.1.0 NVIDIA 285.62",
              name: "NVIDIA GeForce GTX 480", slug: "nvidia-geforce-gtx-480", gpu_vendor: "NVIDIA", driver: "NVIDIA", driver_version: Some("285.62"), software: false },
        Row { vendor: "NVIDIA Corporation", renderer: "NVIDIA GeForce RTX 3080/PCIe/SSE2", version: "4.6.0 NVIDIA 535.183.01",
              name: "NVIDIA GeForce RTX 3080", slug: "nvidia-geforce-rtx-3080", gpu_vendor: "NVIDIA", driver: "NVIDIA", driver_version: Some("535.183.01"), software: false },
        Row { vendor: "NVIDIA Corporation", renderer: "NVIDIA H100 80GB HBM3/PCIe/SSE2", version: "4.6.0 NVIDIA 550.54.15",
              name: "NVIDIA H100 80GB HBM3", slug: "nvidia-h100-80gb-hbm3", gpu_vendor: "NVIDIA", driver: "NVIDIA", driver_version: Some("550.54.15"), software: false },
        Row { vendor: "NVIDIA Corporation", renderer: "Quadro RTX 4000/PCIe/SSE2", version: "4.6.0 NVIDIA 470.223.02",
              name: "NVIDIA Quadro RTX 4000", slug: "nvidia-quadro-rtx-4000", gpu_vendor: "NVIDIA", driver: "NVIDIA", driver_version: Some("470.223.02"), software: false },
        // Mesa software renderers.
        Row { vendor: "Mesa", renderer: "llvmpipe (LLVM 15.0.6, 256 bits)", version: "4.5 (Core Profile) Mesa 23.2.1-1~bpo12+rc2",
              name: "llvmpipe", slug: "llvmpipe", gpu_vendor: "Mesa", driver: "llvmpipe", driver_version: Some("23.2.1"), software: true },
        Row { vendor: "VMware, Inc.", renderer: "Gallium 0.4 on llvmpipe (LLVM 3.4, 128 bits)", version: "3.3 (Core Profile) Mesa 10.1.3",
              name: "llvmpipe", slug: "llvmpipe", gpu_vendor: "Mesa", driver: "llvmpipe", driver_version: Some("10.1.3"), software: true },
        Row { vendor: "VMware, Inc.", renderer: "softpipe", version: "3.3 (Core Profile) Mesa 20.3.5",
              name: "softpipe", slug: "softpipe", gpu_vendor: "Mesa", driver: "softpipe", driver_version: Some("20.3.5"), software: true },
        // Mesa radeonsi and r600.
        Row { vendor: "AMD", renderer: "AMD Radeon RX 6800 (radeonsi, navi21, LLVM 15.0.7, DRM 3.49, 6.1.0)", version: "4.6 (Core Profile) Mesa 23.1.9",
              name: "AMD Radeon RX 6800", slug: "amd-radeon-rx-6800", gpu_vendor: "AMD", driver: "radeonsi", driver_version: Some("23.1.9"), software: false },
        Row { vendor: "X.Org", renderer: "AMD Radeon RX 580 Series (POLARIS10, DRM 3.42.0, 5.15.0-56-generic, LLVM 12.0.0)", version: "4.6 (Core Profile) Mesa 21.2.6",
              name: "AMD Radeon RX 580 Series", slug: "amd-radeon-rx-580-series", gpu_vendor: "AMD", driver: "radeonsi", driver_version: Some("21.2.6"), software: false },
        Row { vendor: "X.Org", renderer: "AMD Radeon (TM) RX 480 Graphics (POLARIS10 / DRM 3.27.0 / 4.19.0-6-amd64, LLVM 7.0.1)", version: "4.5 (Core Profile) Mesa 18.3.6",
              name: "AMD Radeon RX 480 Graphics", slug: "amd-radeon-rx-480-graphics", gpu_vendor: "AMD", driver: "radeonsi", driver_version: Some("18.3.6"), software: false },
        Row { vendor: "X.Org", renderer: "AMD TURKS (DRM 2.50.0 / 5.10.0-23-amd64, LLVM 11.0.1)", version: "3.3 (Core Profile) Mesa 20.3.5",
              name: "AMD TURKS", slug: "amd-turks", gpu_vendor: "AMD", driver: "Mesa", driver_version: Some("20.3.5"), software: false },
        // Mesa Intel: iris, crocus, i965.
        Row { vendor: "Intel", renderer: "Mesa Intel(R) UHD Graphics 620 (KBL GT2)", version: "4.6 (Core Profile) Mesa 23.2.1-1~bpo12+rc2",
              name: "Intel UHD Graphics 620", slug: "intel-uhd-graphics-620", gpu_vendor: "Intel", driver: "iris", driver_version: Some("23.2.1"), software: false },
        Row { vendor: "Intel", renderer: "Mesa Intel(R) Xe Graphics (TGL GT2)", version: "4.6 (Core Profile) Mesa 22.3.6",
              name: "Intel Xe Graphics", slug: "intel-xe-graphics", gpu_vendor: "Intel", driver: "iris", driver_version: Some("22.3.6"), software: false },
        Row { vendor: "Intel", renderer: "Mesa Intel(R) HD Graphics 4000 (IVB GT2)", version: "4.2 (Core Profile) Mesa 22.3.6",
              name: "Intel HD Graphics 4000", slug: "intel-hd-graphics-4000", gpu_vendor: "Intel", driver: "crocus", driver_version: Some("22.3.6"), software: false },
        Row { vendor: "Intel Open Source Technology Center", renderer: "Mesa DRI Intel(R) Haswell Mobile ", version: "3.3 (Core Profile) Mesa 18.3.6",
              name: "Intel Haswell Mobile", slug: "intel-haswell-mobile", gpu_vendor: "Intel", driver: "i965", driver_version: Some("18.3.6"), software: false },
        Row { vendor: "Intel Open Source Technology Center", renderer: "Mesa DRI Intel(R) HD Graphics 620 (Kaby Lake GT2) ", version: "4.5 (Core Profile) Mesa 19.0.8",
              name: "Intel HD Graphics 620", slug: "intel-hd-graphics-620", gpu_vendor: "Intel", driver: "i965", driver_version: Some("19.0.8"), software: false },
        // Mesa nouveau.
        Row { vendor: "nouveau", renderer: "NV124", version: "4.3 (Core Profile) Mesa 22.3.6",
              name: "NVIDIA NV124", slug: "nvidia-nv124", gpu_vendor: "NVIDIA", driver: "nouveau", driver_version: Some("22.3.6"), software: false },
        Row { vendor: "nouveau", renderer: "Gallium 0.4 on NVE7", version: "3.3 (Core Profile) Mesa 11.2.0",
              name: "NVIDIA NVE7", slug: "nvidia-nve7", gpu_vendor: "NVIDIA", driver: "nouveau", driver_version: Some("11.2.0"), software: false },
        // Layers: zink, virgl, D3D12.
        Row { vendor: "Collabora Ltd", renderer: "zink Vulkan 1.3(NVIDIA GeForce RTX 3080 (NVIDIA_PROPRIETARY))", version: "4.6 (Core Profile) Mesa 23.3.0",
              name: "NVIDIA GeForce RTX 3080 (zink)", slug: "nvidia-geforce-rtx-3080-zink", gpu_vendor: "NVIDIA", driver: "zink", driver_version: Some("23.3.0"), software: false },
        Row { vendor: "Collabora Ltd", renderer: "zink Vulkan 1.3(llvmpipe (LLVM 15.0.6, 256 bits))", version: "4.5 (Core Profile) Mesa 23.2.1",
              name: "llvmpipe (zink)", slug: "llvmpipe-zink", gpu_vendor: "Mesa", driver: "zink", driver_version: Some("23.2.1"), software: true },
        Row { vendor: "Red Hat", renderer: "virgl (NVIDIA GeForce RTX 3080/PCIe/SSE2)", version: "4.3 (Core Profile) Mesa 22.3.6",
              name: "NVIDIA GeForce RTX 3080 (virgl)", slug: "nvidia-geforce-rtx-3080-virgl", gpu_vendor: "NVIDIA", driver: "virgl", driver_version: Some("22.3.6"), software: false },
        Row { vendor: "Red Hat", renderer: "virgl", version: "4.3 (Core Profile) Mesa 20.3.5",
              name: "virgl", slug: "virgl", gpu_vendor: "Red Hat", driver: "virgl", driver_version: Some("20.3.5"), software: false },
        Row { vendor: "Microsoft Corporation", renderer: "D3D12 (NVIDIA GeForce RTX 3080)", version: "4.2 (Core Profile) Mesa 23.0.4",
              name: "NVIDIA GeForce RTX 3080 (D3D12)", slug: "nvidia-geforce-rtx-3080-d3d12", gpu_vendor: "NVIDIA", driver: "d3d12", driver_version: Some("23.0.4"), software: false },
        Row { vendor: "Microsoft Corporation", renderer: "D3D12 (Microsoft Basic Render Driver)", version: "4.2 (Core Profile) Mesa 23.0.4",
              name: "Microsoft Basic Render Driver (D3D12)", slug: "microsoft-basic-render-driver-d3d12", gpu_vendor: "Microsoft", driver: "d3d12", driver_version: Some("23.0.4"), software: true },
        Row { vendor: "VMware, Inc.", renderer: "SVGA3D; build: RELEASE;  LLVM;", version: "4.1 (Core Profile) Mesa 23.2.1",
              name: "VMware SVGA3D", slug: "vmware-svga3d", gpu_vendor: "VMware", driver: "svga", driver_version: Some("23.2.1"), software: false },
        // AMD proprietary (Catalyst, AMDGPU-PRO, Adrenalin).
        Row { vendor: "ATI Technologies Inc.", renderer: "AMD Radeon RX 580 Series", version: "4.6.14761 Compatibility Profile Context 21.30.44.01",
              name: "AMD Radeon RX 580 Series", slug: "amd-radeon-rx-580-series", gpu_vendor: "AMD", driver: "AMD", driver_version: Some("21.30.44.01"), software: false },
        Row { vendor: "ATI Technologies Inc.", renderer: "Radeon (TM) RX 480 Graphics", version: "4.5.13399 Compatibility Profile Context 15.201.1151.1008",
              name: "AMD Radeon RX 480 Graphics", slug: "amd-radeon-rx-480-graphics", gpu_vendor: "AMD", driver: "AMD", driver_version: Some("15.201.1151.1008"), software: false },
        Row { vendor: "ATI Technologies Inc.", renderer: "ATI Radeon HD 6750", version: "4.1.10750 Compatibility Profile Context",
              name: "ATI Radeon HD 6750", slug: "ati-radeon-hd-6750", gpu_vendor: "AMD", driver: "AMD", driver_version: None, software: false },
        Row { vendor: "ATI Technologies Inc.", renderer: "ATI Mobility Radeon HD 3650", version: "3.3.10237 Compatibility Profile Context",
              name: "ATI Mobility Radeon HD 3650", slug: "ati-mobility-radeon-hd-3650", gpu_vendor: "AMD", driver: "AMD", driver_version: None, software: false },
        // Vendor drivers elsewhere.
        Row { vendor: "Apple", renderer: "Apple M1", version: "4.1 Metal - 76.3",
              name: "Apple M1", slug: "apple-m1", gpu_vendor: "Apple", driver: "Apple", driver_version: Some("76.3"), software: false },
        Row { vendor: "Intel Inc.", renderer: "Intel(R) Iris(TM) Plus Graphics 655", version: "4.1 INTEL-16.1.11",
              name: "Intel Iris Plus Graphics 655", slug: "intel-iris-plus-graphics-655", gpu_vendor: "Intel", driver: "Intel", driver_version: Some("16.1.11"), software: false },
        Row { vendor: "Intel", renderer: "Intel(R) UHD Graphics 620", version: "4.6.0 - Build 31.0.101.2111",
              name: "Intel UHD Graphics 620", slug: "intel-uhd-graphics-620", gpu_vendor: "Intel", driver: "Intel", driver_version: Some("31.0.101.2111"), software: false },
        Row { vendor: "Microsoft Corporation", renderer: "GDI Generic", version: "1.1.0",
              name: "GDI Generic", slug: "gdi-generic", gpu_vendor: "Microsoft", driver: "Microsoft", driver_version: None, software: true },
    ];

    #[test]
    fn real_renderer_strings() {
        assert!(ROWS.len() >= 15);
        for r in ROWS {
            let id = identify(r.vendor, r.renderer, r.version);
            let expected = GpuIdentity {
                name: r.name.to_owned(),
                slug: r.slug.to_owned(),
                vendor: r.gpu_vendor.to_owned(),
                driver: r.driver.to_owned(),
                driver_version: r.driver_version.map(str::to_owned),
                software: r.software,
            };
            assert_eq!(id, expected, "for renderer {:?}", r.renderer);
        }
    }

    #[test]
    fn the_same_gpu_on_two_driver_generations_has_one_slug() {
        let old = identify("NVIDIA Corporation", "GeForce GTX 480/PCIe/SSE2", "3.3.0");
        let new = identify(
            "NVIDIA Corporation",
            "NVIDIA GeForce GTX 480/PCIe/SSE2",
            "4.6.0 NVIDIA 390.157",
        );
        assert_eq!(old.slug, new.slug);
        assert_eq!(old.driver_version, None);
    }

    #[test]
    fn names_and_slugs_are_never_empty() {
        for (vendor, renderer) in [
            ("", ""),
            ("  ", "   "),
            ("Acme", "()"),
            ("Acme", "™"),
            ("", "(R)(TM)"),
            ("Acme", "/PCIe/SSE2"),
            ("Acme", "zink ()"),
            ("Acme", "Ünïcödé GPU"),
        ] {
            let id = identify(vendor, renderer, "");
            assert!(!id.name.trim().is_empty(), "{renderer:?} -> {id:?}");
            assert!(!id.slug.is_empty(), "{renderer:?} -> {id:?}");
            assert!(!id.vendor.is_empty(), "{renderer:?} -> {id:?}");
            assert!(is_slug(&id.slug), "{renderer:?} -> {id:?}");
        }
        assert_eq!(identify("", "", "").name, "Unknown GPU");
        assert_eq!(identify("Acme", "()", "").name, "()");
    }

    fn is_slug(s: &str) -> bool {
        !s.is_empty()
            && s.len() <= MAX_SLUG
            && s.bytes()
                .all(|b| matches!(b, b'a'..=b'z' | b'0'..=b'9' | b'-'))
            && !s.starts_with('-')
            && !s.ends_with('-')
            && !s.contains("--")
    }

    #[test]
    fn slugs_are_bounded_and_clean() {
        assert_eq!(
            slug("NVIDIA  GeForce -- GTX_480!"),
            "nvidia-geforce-gtx-480"
        );
        assert_eq!(slug("---"), "unknown");
        assert_eq!(slug("Ünïcödé GPU"), "n-c-d-gpu");
        let long = slug(&"Radeon ".repeat(40));
        assert!(long.len() <= MAX_SLUG && is_slug(&long), "{long}");
        // A cut that lands on a dash does not leave it dangling.
        let s = slug(&format!("{} b", "a".repeat(MAX_SLUG - 1)));
        assert!(is_slug(&s), "{s}");
        for r in ROWS {
            assert!(is_slug(r.slug), "{}", r.slug);
        }
    }

    #[test]
    fn trademarks_and_whitespace_are_dropped() {
        let id = identify(
            "ATI Technologies Inc.",
            "  AMD   Radeon(TM)  R9 Fury ™ Series ",
            "4.5.13399 Compatibility Profile Context 15.201",
        );
        assert_eq!(id.name, "AMD Radeon R9 Fury Series");
        assert_eq!(id.driver_version.as_deref(), Some("15.201"));
        let id = identify(
            "Intel",
            "Intel® Arc™ A770 Graphics",
            "4.6.0 - Build 31.0.101.4502",
        );
        assert_eq!(id.name, "Intel Arc A770 Graphics");
    }

    fn machine(renderer: &str, cpu: &str, threads: u32) -> crate::Machine {
        crate::Machine {
            gl_vendor: "Mesa".to_owned(),
            gl_renderer: renderer.to_owned(),
            gl_version: "4.5 (Core Profile) Mesa 24.0.9".to_owned(),
            glsl_version: "4.50".to_owned(),
            context: "egl".to_owned(),
            os: "Linux".to_owned(),
            kernel: "6.1".to_owned(),
            cpu: cpu.to_owned(),
            cpu_cores: threads,
            memory_mb: 4096,
            gpu: None,
        }
    }

    #[test]
    fn software_renderers_are_keyed_by_cpu_and_threads() {
        let small = identify_machine(&machine(
            "llvmpipe (LLVM 15.0.6, 256 bits)",
            "AMD EPYC 7B13",
            2,
        ));
        assert_eq!(small.name, "llvmpipe · AMD EPYC 7B13 · 2 threads");
        assert_eq!(small.slug, "llvmpipe-amd-epyc-7b13-2-threads");
        assert_eq!(small.driver_version.as_deref(), Some("24.0.9"));
        let big = identify_machine(&machine(
            "llvmpipe (LLVM 15.0.6, 256 bits)",
            "AMD EPYC 7B13 64-Core Processor",
            96,
        ));
        assert_eq!(big.name, "llvmpipe · AMD EPYC 7B13 · 96 threads");
        assert_ne!(small.slug, big.slug);
        let intel = identify_machine(&machine(
            "llvmpipe (LLVM 15.0.6, 256 bits)",
            "Intel(R) Xeon(R) CPU @ 2.20GHz",
            1,
        ));
        assert_eq!(intel.name, "llvmpipe · Intel Xeon CPU @ 2.20GHz · 1 thread");
        assert_eq!(cpu_label("  "), "unknown CPU");
        // A hardware GPU is the same whatever CPU drives it.
        let gpu = identify_machine(&machine("AMD Radeon RX 6800 (radeonsi, navi21)", "X", 8));
        assert_eq!(gpu.name, "AMD Radeon RX 6800");
        assert_eq!(
            gpu.slug,
            identify_machine(&machine("AMD Radeon RX 6800 (radeonsi, navi21)", "Y", 2)).slug
        );
    }

    #[test]
    fn versions_order_numerically() {
        use std::cmp::Ordering::*;
        assert_eq!(cmp_versions("22.3.6", "24.0.9"), Less);
        assert_eq!(cmp_versions("23.1.10", "23.1.9"), Greater);
        assert_eq!(cmp_versions("9.0", "10.0"), Less);
        assert_eq!(cmp_versions("550.54.14", "550.54.14"), Equal);
        assert_eq!(cmp_versions("24.0", "24.0.1"), Less);
        assert!(is_version("23.1.9") && is_version("550"));
        for bad in ["", "23..1", "v23", "23.1.9-rc", ".1", "1."] {
            assert!(!is_version(bad), "{bad}");
        }
    }

    #[test]
    fn driver_versions() {
        assert_eq!(
            driver_version("4.6.0 NVIDIA 535.183.01").as_deref(),
            Some("535.183.01")
        );
        assert_eq!(
            driver_version("4.5 (Core Profile) Mesa 24.1.0-devel (git-1b2c3d4e5f)").as_deref(),
            Some("24.1.0")
        );
        assert_eq!(driver_version("3.0 Mesa 23.2.1").as_deref(), Some("23.2.1"));
        assert_eq!(driver_version("4.6 Mesa").as_deref(), None);
        assert_eq!(driver_version("").as_deref(), None);
        assert_eq!(
            driver_version("OpenGL ES 3.2 Mesa 23.2.1").as_deref(),
            Some("23.2.1")
        );
    }
}
