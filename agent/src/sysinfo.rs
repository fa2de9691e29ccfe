//! System facts for the run's `machine` section, read from `/etc` and `/proc` (Linux). On other
//! systems, or when a file is missing, a field says `unknown` (or 0) rather than failing the run:
//! these facts describe a result, they are not needed to measure it. Also where the agent keeps
//! its own files ([`data_dir`]). With `gl::context` this is what a port to another system
//! changes (`docs/porting.md`).

use std::fs;
use std::path::PathBuf;

/// The folder of the agent's spool and history: `$XDG_DATA_HOME/glperf`, else
/// `~/.local/share/glperf`; `None` when neither variable is set (callers then use the current
/// folder).
pub fn data_dir() -> Option<PathBuf> {
    let data = std::env::var_os("XDG_DATA_HOME")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| {
            std::env::var_os("HOME")
                .filter(|v| !v.is_empty())
                .map(|h| PathBuf::from(h).join(".local/share"))
        })?;
    Some(data.join("glperf"))
}

/// OS, kernel, CPU and memory of this machine.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SystemInfo {
    /// `PRETTY_NAME` of `/etc/os-release`, e.g. `Ubuntu 24.04.1 LTS`.
    pub os: String,
    /// `/proc/sys/kernel/osrelease` (what `uname -r` prints).
    pub kernel: String,
    /// First `model name` of `/proc/cpuinfo`.
    pub cpu: String,
    /// Cores this process may use (`std::thread::available_parallelism`).
    pub cpu_cores: u32,
    /// `MemTotal` of `/proc/meminfo`, MiB.
    pub memory_mb: u64,
}

const UNKNOWN: &str = "unknown";

/// Reads everything; never fails.
pub fn collect() -> SystemInfo {
    let read = |path: &str| fs::read_to_string(path).unwrap_or_default();
    SystemInfo {
        os: os_pretty_name(&read("/etc/os-release"))
            .or_else(|| os_pretty_name(&read("/usr/lib/os-release")))
            .unwrap_or_else(|| std::env::consts::OS.to_owned()),
        kernel: non_empty(read("/proc/sys/kernel/osrelease").trim()),
        cpu: cpu_model(&read("/proc/cpuinfo")).unwrap_or_else(|| UNKNOWN.to_owned()),
        cpu_cores: std::thread::available_parallelism()
            .map_or(1, |n| u32::try_from(n.get()).unwrap_or(u32::MAX)),
        memory_mb: mem_total_mb(&read("/proc/meminfo")).unwrap_or(0),
    }
}

fn non_empty(s: &str) -> String {
    if s.is_empty() {
        UNKNOWN.to_owned()
    } else {
        s.to_owned()
    }
}

/// `PRETTY_NAME="..."` of an os-release file (quotes and shell escapes removed).
pub fn os_pretty_name(os_release: &str) -> Option<String> {
    let value = os_release
        .lines()
        .find_map(|l| l.trim().strip_prefix("PRETTY_NAME="))?
        .trim();
    let unquoted = value
        .strip_prefix('"')
        .and_then(|v| v.strip_suffix('"'))
        .or_else(|| value.strip_prefix('\'').and_then(|v| v.strip_suffix('\'')))
        .unwrap_or(value);
    let name = unquoted.replace("\\\"", "\"").replace("\\\\", "\\");
    (!name.is_empty()).then_some(name)
}

/// First `model name` of `/proc/cpuinfo` (x86), else `Model`/`Hardware` (ARM boards).
pub fn cpu_model(cpuinfo: &str) -> Option<String> {
    ["model name", "Model", "Hardware"].iter().find_map(|key| {
        cpuinfo.lines().find_map(|l| {
            let (k, v) = l.split_once(':')?;
            (k.trim() == *key && !v.trim().is_empty()).then(|| v.trim().to_owned())
        })
    })
}

/// `MemTotal` of `/proc/meminfo` in MiB.
pub fn mem_total_mb(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find_map(|l| l.strip_prefix("MemTotal:"))?;
    let mut parts = line.split_whitespace();
    let value: u64 = parts.next()?.parse().ok()?;
    match parts.next() {
        Some("kB") | None => Some(value / 1024),
        Some(_) => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_os_release() {
        let f = "NAME=\"Ubuntu\"\nPRETTY_NAME=\"Ubuntu 24.04.1 LTS\"\nID=ubuntu\n";
        assert_eq!(os_pretty_name(f).as_deref(), Some("Ubuntu 24.04.1 LTS"));
        assert_eq!(
            os_pretty_name("PRETTY_NAME=Arch\n").as_deref(),
            Some("Arch")
        );
        assert_eq!(os_pretty_name("ID=x\n"), None);
    }

    #[test]
    fn parses_cpuinfo_and_meminfo() {
        let cpu = "processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel name\t: AMD EPYC 7B13\n";
        assert_eq!(cpu_model(cpu).as_deref(), Some("AMD EPYC 7B13"));
        assert_eq!(
            cpu_model("Hardware\t: BCM2835\n").as_deref(),
            Some("BCM2835")
        );
        assert_eq!(
            mem_total_mb("MemTotal:       24684000 kB\nMemFree: 1 kB\n"),
            Some(24105)
        );
        assert_eq!(mem_total_mb("MemFree: 1 kB\n"), None);
    }

    #[test]
    fn collects_this_machine() {
        let info = collect();
        assert!(info.cpu_cores >= 1);
        assert!(!info.os.is_empty() && !info.kernel.is_empty() && !info.cpu.is_empty());
        if cfg!(target_os = "linux") {
            assert!(info.memory_mb > 0);
            assert_ne!(info.kernel, UNKNOWN);
        }
    }
}
