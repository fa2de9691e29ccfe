//! What Linux's sysfs says about a GPU, found from its DRM node (`/dev/dri/card1` →
//! `/sys/class/drm/card1/device/…`). Every path is taken under a root (`/` on a machine, a
//! temporary directory in the tests), and every missing or unreadable file just leaves its fact
//! unknown.
//!
//! - PCI ids: `device/vendor`, `device/device`, `device/revision` (`0x10de`, `0x06c0`, `0xa3`).
//! - Video memory: amdgpu's `device/mem_info_vram_total` (bytes).
//! - Highest core clock: amdgpu's `device/pp_dpm_sclk` (the highest `NNNMhz` level); i915's
//!   `gt_RP0_freq_mhz` (the hardware's highest non-boost frequency), else `gt_max_freq_mhz`
//!   (the cap software set, RP0 by default), at the card or under `gt/gt0/` as `rps_…`; xe's
//!   `device/tile0/gt0/freq0/rp0_freq`, else `…/max_freq`.

use std::fs;
use std::path::{Path, PathBuf};

/// What the sysfs files of one DRM device said; `None` where a file was missing or unreadable.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SysfsFacts {
    pub pci_vendor_id: Option<u32>,
    pub pci_device_id: Option<u32>,
    pub pci_revision: Option<u32>,
    pub vram_mb: Option<u32>,
    pub max_core_clock_mhz: Option<u32>,
    /// The kernel driver bound to the device (`amdgpu`, `i915`, `xe`, `nvidia`), for the log.
    pub driver: Option<String>,
    /// The PCI address, `0000:01:00.0` (what NVML looks a device up by).
    pub pci_bus_id: Option<String>,
}

/// The DRM node's name in `/sys/class/drm`: `/dev/dri/card1` → `card1`,
/// `/dev/dri/renderD128` → `renderD128`.
pub fn node_name(node: &Path) -> Option<String> {
    let name = node.file_name()?.to_str()?;
    let valid = !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric());
    valid.then(|| name.to_owned())
}

/// Reads every fact sysfs has about DRM node `node` (`card1` or `renderD128`) under `root`.
pub fn read(root: &Path, node: &str) -> SysfsFacts {
    let class = root.join("sys/class/drm");
    let device = class.join(node).join("device");
    // The card node's own directory (i915 keeps its frequencies there, not under `device/`):
    // `device/drm/` lists every node of the device (`card1`, `renderD128`).
    let card = if node.starts_with("card") {
        class.join(node)
    } else {
        card_of(&device).unwrap_or_else(|| class.join(node))
    };
    let mut facts = SysfsFacts {
        pci_vendor_id: hex_file(&device.join("vendor")).filter(|v| *v <= 0xFFFF),
        pci_device_id: hex_file(&device.join("device")).filter(|v| *v <= 0xFFFF),
        pci_revision: hex_file(&device.join("revision")).filter(|v| *v <= 0xFF),
        vram_mb: vram_mb(&device),
        max_core_clock_mhz: None,
        driver: link_name(&device.join("driver")),
        pci_bus_id: link_name(&device).filter(|b| is_pci_address(b)),
    };
    facts.max_core_clock_mhz = amdgpu_sclk(&device)
        .or_else(|| i915_clock(&card))
        .or_else(|| xe_clock(&device));
    facts
}

fn card_of(device: &Path) -> Option<PathBuf> {
    let mut cards: Vec<String> = fs::read_dir(device.join("drm"))
        .ok()?
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| n.starts_with("card") && n[4..].chars().all(|c| c.is_ascii_digit()))
        .collect();
    cards.sort();
    Some(device.join("drm").join(cards.first()?))
}

fn read_trimmed(path: &Path) -> Option<String> {
    match fs::read_to_string(path) {
        Ok(s) => Some(s.trim().to_owned()),
        Err(e) => {
            tracing::debug!("gpu facts: {}: {e}", path.display());
            None
        }
    }
}

/// A file holding one hexadecimal number, `0x10de` (sysfs PCI ids).
fn hex_file(path: &Path) -> Option<u32> {
    let s = read_trimmed(path)?;
    let digits = s.strip_prefix("0x").or_else(|| s.strip_prefix("0X"))?;
    u32::from_str_radix(digits, 16).ok()
}

/// A file holding one decimal number.
fn dec_file(path: &Path) -> Option<u64> {
    read_trimmed(path)?.parse().ok()
}

fn link_name(path: &Path) -> Option<String> {
    let target = fs::read_link(path).ok()?;
    Some(target.file_name()?.to_str()?.to_owned())
}

/// `0000:01:00.0`: domain, bus, device and function in hexadecimal.
fn is_pci_address(s: &str) -> bool {
    let b = s.as_bytes();
    b.len() == 12
        && b[4] == b':'
        && b[7] == b':'
        && b[10] == b'.'
        && s.chars()
            .enumerate()
            .all(|(i, c)| matches!(i, 4 | 7 | 10) || c.is_ascii_hexdigit())
}

/// amdgpu's total VRAM, bytes → MiB.
fn vram_mb(device: &Path) -> Option<u32> {
    let bytes = dec_file(&device.join("mem_info_vram_total"))?;
    u32::try_from(bytes / (1024 * 1024))
        .ok()
        .filter(|mb| *mb > 0)
}

/// The highest `NNNMhz` of amdgpu's `pp_dpm_sclk` (`0: 500Mhz`, `1: 2100Mhz *`, ...).
pub fn parse_dpm_levels(text: &str) -> Option<u32> {
    text.lines()
        .filter_map(|line| {
            let (_, level) = line.split_once(':')?;
            let token = level.split_whitespace().next()?;
            let lower = token.to_ascii_lowercase();
            lower.strip_suffix("mhz")?.parse::<u32>().ok()
        })
        .filter(|mhz| *mhz > 0)
        .max()
}

fn amdgpu_sclk(device: &Path) -> Option<u32> {
    parse_dpm_levels(&read_trimmed(&device.join("pp_dpm_sclk"))?)
}

fn mhz_file(path: &Path) -> Option<u32> {
    dec_file(path)
        .and_then(|v| u32::try_from(v).ok())
        .filter(|v| *v > 0)
}

fn first_mhz(paths: &[PathBuf]) -> Option<u32> {
    paths.iter().find_map(|p| mhz_file(p))
}

fn i915_clock(card: &Path) -> Option<u32> {
    let gt0 = card.join("gt/gt0");
    first_mhz(&[
        card.join("gt_RP0_freq_mhz"),
        gt0.join("rps_RP0_freq_mhz"),
        card.join("gt_max_freq_mhz"),
        gt0.join("rps_max_freq_mhz"),
    ])
}

fn xe_clock(device: &Path) -> Option<u32> {
    let freq = device.join("tile0/gt0/freq0");
    first_mhz(&[freq.join("rp0_freq"), freq.join("max_freq")])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fake sysfs tree: `files` relative to the root, and `links` (path, target).
    fn tree(files: &[(&str, &str)], links: &[(&str, &str)]) -> tempfile::TempDir {
        let dir = tempfile::tempdir().expect("tempdir");
        for (path, text) in files {
            let p = dir.path().join(path);
            fs::create_dir_all(p.parent().expect("parent")).expect("mkdir");
            fs::write(&p, text).expect("write");
        }
        for (path, target) in links {
            let p = dir.path().join(path);
            fs::create_dir_all(p.parent().expect("parent")).expect("mkdir");
            let target = dir.path().join(target);
            fs::create_dir_all(&target).expect("mkdir target");
            #[cfg(unix)]
            std::os::unix::fs::symlink(&target, &p).expect("symlink");
        }
        dir
    }

    #[test]
    fn amdgpu_gives_ids_vram_and_the_highest_sclk_level() {
        let pci = "sys/devices/pci0000:00/0000:00:01.0/0000:03:00.0";
        let dir = tree(
            &[
                (&format!("{pci}/vendor"), "0x1002\n"),
                (&format!("{pci}/device"), "0x73bf\n"),
                (&format!("{pci}/revision"), "0xc1\n"),
                (&format!("{pci}/mem_info_vram_total"), "17163091968\n"),
                (
                    &format!("{pci}/pp_dpm_sclk"),
                    "0: 500Mhz \n1: 1600Mhz *\n2: 2575Mhz \n",
                ),
            ],
            &[
                ("sys/class/drm/card1", "sys/devices/x/drm/card1"),
                ("sys/class/drm/card1/device", pci),
                (&format!("{pci}/driver"), "sys/bus/pci/drivers/amdgpu"),
            ],
        );
        let f = read(dir.path(), "card1");
        assert_eq!(f.pci_vendor_id, Some(0x1002));
        assert_eq!(f.pci_device_id, Some(0x73bf));
        assert_eq!(f.pci_revision, Some(0xc1));
        assert_eq!(f.vram_mb, Some(16368));
        assert_eq!(f.max_core_clock_mhz, Some(2575));
        assert_eq!(f.driver.as_deref(), Some("amdgpu"));
        assert_eq!(f.pci_bus_id.as_deref(), Some("0000:03:00.0"));
    }

    #[test]
    fn i915_clock_is_read_at_the_card_even_from_the_render_node() {
        // The render node's device lists the card node beside it; the card directory holds
        // the frequencies. No VRAM file: integrated graphics have none.
        let pci = "sys/devices/pci0000:00/0000:00:02.0";
        let dir = tree(
            &[
                (&format!("{pci}/vendor"), "0x8086\n"),
                (&format!("{pci}/device"), "0x9a49\n"),
                (&format!("{pci}/revision"), "0x01\n"),
                (&format!("{pci}/drm/card0/gt_max_freq_mhz"), "1300\n"),
                (&format!("{pci}/drm/card0/gt_min_freq_mhz"), "100\n"),
                (&format!("{pci}/drm/renderD128/dev"), "226:128\n"),
            ],
            &[("sys/class/drm/renderD128/device", pci)],
        );
        let f = read(dir.path(), "renderD128");
        assert_eq!(
            (f.pci_vendor_id, f.pci_device_id, f.pci_revision),
            (Some(0x8086), Some(0x9a49), Some(1))
        );
        assert_eq!(f.max_core_clock_mhz, Some(1300));
        assert_eq!(f.vram_mb, None);
    }

    #[test]
    fn i915_prefers_the_hardware_rp0_and_reads_gt0() {
        let dir = tree(
            &[
                ("sys/class/drm/card0/device/vendor", "0x8086"),
                ("sys/class/drm/card0/gt/gt0/rps_RP0_freq_mhz", "2400\n"),
                ("sys/class/drm/card0/gt/gt0/rps_max_freq_mhz", "1800\n"),
            ],
            &[],
        );
        assert_eq!(read(dir.path(), "card0").max_core_clock_mhz, Some(2400));
        let dir = tree(
            &[("sys/class/drm/card0/gt/gt0/rps_max_freq_mhz", "1800\n")],
            &[],
        );
        assert_eq!(read(dir.path(), "card0").max_core_clock_mhz, Some(1800));
    }

    #[test]
    fn xe_frequencies_live_under_the_tile() {
        let dir = tree(
            &[
                ("sys/class/drm/card0/device/vendor", "0x8086\n"),
                (
                    "sys/class/drm/card0/device/tile0/gt0/freq0/max_freq",
                    "2050\n",
                ),
            ],
            &[],
        );
        assert_eq!(read(dir.path(), "card0").max_core_clock_mhz, Some(2050));
    }

    #[test]
    fn a_device_without_these_files_knows_nothing_and_does_not_fail() {
        // The files exist but say nothing usable (an odd driver), or there is no device at all.
        let dir = tree(
            &[
                ("sys/class/drm/card0/device/vendor", "nvidia\n"),
                ("sys/class/drm/card0/device/device", "0x123456\n"),
                ("sys/class/drm/card0/device/mem_info_vram_total", "0\n"),
                ("sys/class/drm/card0/device/pp_dpm_sclk", "garbage\n"),
                ("sys/class/drm/card0/gt_max_freq_mhz", "0\n"),
            ],
            &[],
        );
        let f = read(dir.path(), "card0");
        assert_eq!(f, SysfsFacts::default());
        let empty = tempfile::tempdir().expect("tempdir");
        assert_eq!(read(empty.path(), "card7"), SysfsFacts::default());
        assert_eq!(read(empty.path(), "renderD128"), SysfsFacts::default());
    }

    #[test]
    fn parses_dpm_levels_and_node_names() {
        assert_eq!(parse_dpm_levels("0: 300Mhz\n1: 2100Mhz *\n"), Some(2100));
        assert_eq!(parse_dpm_levels("S: 19Mhz *\n0: 500MHz\n"), Some(500));
        assert_eq!(parse_dpm_levels(""), None);
        assert_eq!(
            node_name(Path::new("/dev/dri/card1")).as_deref(),
            Some("card1")
        );
        assert_eq!(
            node_name(Path::new("/dev/dri/renderD128")).as_deref(),
            Some("renderD128")
        );
        assert_eq!(node_name(Path::new("/dev/dri/../..")), None);
        assert!(is_pci_address("0000:01:00.0") && !is_pci_address("card1"));
    }
}
