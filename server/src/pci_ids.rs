//! Vendor and device names from the PCI ID database (`pci.ids`, Debian's `hwdata` package:
//! `/usr/share/hwdata/pci.ids`, also `/usr/share/misc/pci.ids`), read once at start-up
//! (`--pci-ids`, `GLPERF_PCI_IDS`). A missing or unreadable file means the names are unknown
//! (logged once); the pages then show the PCI ids alone. The GPU's canonical name and slug
//! stay derived from `GL_RENDERER`: these names only describe the PCI device.
//!
//! The format: `vendor  name` lines (four hex digits, two spaces), each followed by its
//! devices as `\tdevice  name` lines; subsystems (`\t\t…`), comments (`#`) and the device
//! classes at the end (`C 03  Display controller`, with their own tab-indented lines) are
//! skipped.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, RwLock};

/// Where `pci.ids` is looked for when nothing else is said.
pub const DEFAULT_PATH: &str = "/usr/share/hwdata/pci.ids";
/// The environment variable (and `--pci-ids` flag) that says where it is.
pub const ENV: &str = "GLPERF_PCI_IDS";

/// Vendors and their devices by id.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct PciIds {
    vendors: HashMap<u16, Vendor>,
}

#[derive(Debug, Default, Clone, PartialEq, Eq)]
struct Vendor {
    name: String,
    devices: HashMap<u16, String>,
}

/// `1234  Name` → (0x1234, "Name").
fn id_and_name(line: &str) -> Option<(u16, &str)> {
    let (id, name) = line.split_once("  ")?;
    if id.len() != 4 {
        return None;
    }
    let id = u16::from_str_radix(id, 16).ok()?;
    let name = name.trim();
    (!name.is_empty()).then_some((id, name))
}

impl PciIds {
    /// Parses the text of a `pci.ids` file; lines it does not understand are skipped.
    pub fn parse(text: &str) -> PciIds {
        let mut ids = PciIds::default();
        let mut current: Option<u16> = None;
        for line in text.lines() {
            if line.starts_with('#') || line.trim().is_empty() {
                continue;
            }
            if let Some(rest) = line.strip_prefix('\t') {
                if rest.starts_with('\t') {
                    continue; // a subsystem
                }
                let (Some(vendor), Some((device, name))) = (current, id_and_name(rest)) else {
                    continue;
                };
                if let Some(v) = ids.vendors.get_mut(&vendor) {
                    v.devices.insert(device, name.to_owned());
                }
                continue;
            }
            // A vendor line, or the start of the class list (`C 03  …`): devices after it
            // belong to no vendor.
            current = id_and_name(line).map(|(id, name)| {
                ids.vendors.entry(id).or_insert_with(|| Vendor {
                    name: name.to_owned(),
                    devices: HashMap::new(),
                });
                id
            });
        }
        ids
    }

    /// Reads and parses `path`.
    pub fn load(path: &Path) -> std::io::Result<PciIds> {
        Ok(PciIds::parse(&std::fs::read_to_string(path)?))
    }

    pub fn vendor(&self, vendor: u16) -> Option<&str> {
        self.vendors.get(&vendor).map(|v| v.name.as_str())
    }

    pub fn device(&self, vendor: u16, device: u16) -> Option<&str> {
        self.vendors
            .get(&vendor)?
            .devices
            .get(&device)
            .map(String::as_str)
    }

    pub fn is_empty(&self) -> bool {
        self.vendors.is_empty()
    }

    /// Vendors known.
    pub fn vendors(&self) -> usize {
        self.vendors.len()
    }
}

static CURRENT: RwLock<Option<Arc<PciIds>>> = RwLock::new(None);

/// Loads the database at `path` for this process (what the server does at start-up); a
/// missing or unreadable file leaves the names unknown and says so in the log.
pub fn install(path: &Path) -> Arc<PciIds> {
    let ids = Arc::new(match PciIds::load(path) {
        Ok(ids) => {
            tracing::info!(
                path = %path.display(),
                vendors = ids.vendors(),
                "PCI ID database read"
            );
            ids
        }
        Err(e) => {
            tracing::warn!(
                path = %path.display(),
                error = %e,
                "no PCI ID database: PCI vendor and device names are unknown (install hwdata, or \
                 set --pci-ids / {ENV})"
            );
            PciIds::default()
        }
    });
    *CURRENT.write().unwrap_or_else(|e| e.into_inner()) = Some(ids.clone());
    ids
}

/// The database in use: the one [`install`]ed, else (a server embedded in a test or a bench)
/// the one `GLPERF_PCI_IDS` or [`DEFAULT_PATH`] names, read on first use.
pub fn current() -> Arc<PciIds> {
    if let Some(ids) = CURRENT.read().unwrap_or_else(|e| e.into_inner()).as_ref() {
        return ids.clone();
    }
    let path = std::env::var_os(ENV)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(DEFAULT_PATH));
    let mut slot = CURRENT.write().unwrap_or_else(|e| e.into_inner());
    if let Some(ids) = slot.as_ref() {
        return ids.clone();
    }
    let ids = Arc::new(PciIds::load(&path).unwrap_or_else(|e| {
        tracing::info!(path = %path.display(), error = %e, "no PCI ID database: names unknown");
        PciIds::default()
    }));
    *slot = Some(ids.clone());
    ids
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLE: &str = "\
# List of PCI ID's
#\tdevice  device_name
10de  NVIDIA Corporation
\t06c0  GF100 [GeForce GTX 480]
\t\t10de 075f  GeForce GTX 480
\t2684  AD102 [GeForce RTX 4090]
1002  Advanced Micro Devices, Inc. [AMD/ATI]
\t73bf  Navi 21 [Radeon RX 6800/6800 XT / 6900 XT]
8086  Intel Corporation

C 03  Display controller
\t00  VGA compatible controller
\t\t00  VGA controller
";

    #[test]
    fn vendors_devices_and_nothing_else() {
        let ids = PciIds::parse(SAMPLE);
        assert_eq!(ids.vendor(0x10de), Some("NVIDIA Corporation"));
        assert_eq!(ids.device(0x10de, 0x06c0), Some("GF100 [GeForce GTX 480]"));
        assert_eq!(ids.device(0x10de, 0x2684), Some("AD102 [GeForce RTX 4090]"));
        assert_eq!(
            ids.device(0x1002, 0x73bf),
            Some("Navi 21 [Radeon RX 6800/6800 XT / 6900 XT]")
        );
        assert_eq!(ids.vendor(0x8086), Some("Intel Corporation"));
        // A subsystem is not a device; classes are not vendors.
        assert_eq!(ids.device(0x10de, 0x075f), None);
        assert_eq!(ids.device(0x8086, 0x0000), None);
        assert_eq!(ids.vendors(), 3);
        assert_eq!(ids.vendor(0xffff), None);
    }

    #[test]
    fn a_missing_file_is_an_error_and_garbage_is_empty() {
        assert!(PciIds::load(Path::new("/nonexistent/pci.ids")).is_err());
        assert!(PciIds::parse("not a database\n\tat all\n").is_empty());
        assert!(PciIds::parse("").is_empty());
    }
}
