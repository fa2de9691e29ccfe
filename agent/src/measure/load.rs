//! What else used the machine while a scene was measured.
//!
//! A benchmark on a shared machine measures the machine's other work too; the error bars
//! include that noise, and the run says how much there was. Read between stretches (never per
//! frame) from Linux `/proc`: CPU time stolen by the hypervisor and CPU time used by other
//! processes (all busy time minus this process's, whose threads include a software
//! rasteriser's), the load average, and the CPU clock where the kernel reports it. On other
//! systems every field is `None` and nothing is flagged.

use std::fs;

use glperf_shared::LoadInfo;

/// Other processes using this fraction of all CPUs' time make a result "busy" ...
pub const BUSY_OTHER_FRAC: f64 = 0.25;
/// ... as does the hypervisor stealing this fraction.
pub const BUSY_STEAL_FRAC: f64 = 0.10;

/// CPU time counters at one instant, in clock ticks (`USER_HZ`, the unit of both files).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CpuTimes {
    /// Σ of every field of the `cpu` line of `/proc/stat` (all CPUs, all states).
    pub total: u64,
    /// user + nice + system + irq + softirq of all CPUs.
    pub busy: u64,
    pub steal: u64,
    /// utime + stime of this process (all its threads).
    pub own: u64,
}

impl CpuTimes {
    /// Parses the aggregate `cpu` line of `/proc/stat` and fields 14–15 of `/proc/self/stat`.
    pub fn parse(proc_stat: &str, self_stat: &str) -> Option<Self> {
        let line = proc_stat.lines().find(|l| l.starts_with("cpu "))?;
        let v: Vec<u64> = line
            .split_whitespace()
            .skip(1)
            .map(|x| x.parse().unwrap_or(0))
            .collect();
        let get = |i: usize| v.get(i).copied().unwrap_or(0);
        // user nice system idle iowait irq softirq steal guest guest_nice; guest time is
        // already counted in user, so the total leaves it out.
        let total = (0..8).map(get).sum();
        let busy = get(0) + get(1) + get(2) + get(5) + get(6);
        // The command name may hold spaces and parentheses: fields count from the last ')'.
        let rest = &self_stat[self_stat.rfind(')')? + 1..];
        let f: Vec<&str> = rest.split_whitespace().collect();
        // After ')' come field 3 (state) onward: utime is field 14, stime 15.
        let utime: u64 = f.get(11)?.parse().ok()?;
        let stime: u64 = f.get(12)?.parse().ok()?;
        Some(Self {
            total,
            busy,
            steal: get(7),
            own: utime + stime,
        })
    }

    /// Reads both files now; `None` where they do not exist.
    pub fn read() -> Option<Self> {
        let stat = fs::read_to_string("/proc/stat").ok()?;
        let own = fs::read_to_string("/proc/self/stat").ok()?;
        Self::parse(&stat, &own)
    }
}

/// The first number of `/proc/loadavg`.
pub fn parse_loadavg(s: &str) -> Option<f64> {
    s.split_whitespace().next()?.parse().ok()
}

/// Mean of the `cpu MHz` lines of `/proc/cpuinfo` (x86; other architectures may lack them).
pub fn parse_cpu_mhz(cpuinfo: &str) -> Option<f64> {
    let v: Vec<f64> = cpuinfo
        .lines()
        .filter(|l| l.starts_with("cpu MHz"))
        .filter_map(|l| l.split(':').nth(1)?.trim().parse().ok())
        .collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Where the counters come from: `/proc` in the agent, nothing in simulated tests.
pub trait LoadProbe {
    fn cpu_times(&mut self) -> Option<CpuTimes>;
    /// Load average and CPU clock, read once per round.
    fn loadavg_and_mhz(&mut self) -> (Option<f64>, Option<f64>);
}

/// Reads Linux `/proc`.
pub struct ProcLoad;

impl LoadProbe for ProcLoad {
    fn cpu_times(&mut self) -> Option<CpuTimes> {
        CpuTimes::read()
    }
    fn loadavg_and_mhz(&mut self) -> (Option<f64>, Option<f64>) {
        let load = fs::read_to_string("/proc/loadavg")
            .ok()
            .and_then(|s| parse_loadavg(&s));
        let mhz = fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|s| parse_cpu_mhz(&s));
        (load, mhz)
    }
}

/// Reads nothing (simulated sources, platforms without `/proc`).
pub struct NoLoad;

/// The probe a real run measures with: Linux `/proc`; on other systems nothing yet, so their
/// runs' load fields are null (`docs/porting.md`: a port reads its system's counters here).
pub fn system_probe() -> Box<dyn LoadProbe> {
    #[cfg(target_os = "linux")]
    let probe = Box::new(ProcLoad);
    #[cfg(not(target_os = "linux"))]
    let probe = Box::new(NoLoad);
    probe
}

impl LoadProbe for NoLoad {
    fn cpu_times(&mut self) -> Option<CpuTimes> {
        None
    }
    fn loadavg_and_mhz(&mut self) -> (Option<f64>, Option<f64>) {
        (None, None)
    }
}

/// Sums of the counters over one scene's stretches.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LoadTotals {
    total: u64,
    other_busy: u64,
    steal: u64,
    stretches: u32,
    loadavg_max: Option<f64>,
    mhz_min: Option<f64>,
    mhz_max: Option<f64>,
}

impl LoadTotals {
    /// Adds the difference between the counters before and after one stretch.
    pub fn add_stretch(&mut self, before: Option<CpuTimes>, after: Option<CpuTimes>) {
        let (Some(b), Some(a)) = (before, after) else {
            return;
        };
        let total = a.total.saturating_sub(b.total);
        let busy = a.busy.saturating_sub(b.busy);
        let own = a.own.saturating_sub(b.own);
        self.total += total;
        self.other_busy += busy.saturating_sub(own);
        self.steal += a.steal.saturating_sub(b.steal);
        self.stretches += 1;
    }

    /// Takes the load average and clock read after a round this scene ran in.
    pub fn add_round(&mut self, loadavg: Option<f64>, mhz: Option<f64>) {
        let max = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(x), Some(y)) => Some(x.max(y)),
            (x, y) => x.or(y),
        };
        let min = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(x), Some(y)) => Some(x.min(y)),
            (x, y) => x.or(y),
        };
        self.loadavg_max = max(self.loadavg_max, loadavg);
        self.mhz_min = min(self.mhz_min, mhz);
        self.mhz_max = max(self.mhz_max, mhz);
    }

    /// The report, or `None` when nothing could be read.
    pub fn info(&self) -> Option<LoadInfo> {
        let frac = |x: u64| (self.total > 0).then(|| x as f64 / self.total as f64);
        let steal = frac(self.steal);
        let other = frac(self.other_busy);
        if steal.is_none() && self.loadavg_max.is_none() && self.mhz_min.is_none() {
            return None;
        }
        let busy = other.is_some_and(|o| o > BUSY_OTHER_FRAC)
            || steal.is_some_and(|s| s > BUSY_STEAL_FRAC);
        Some(LoadInfo {
            steal_frac: steal,
            other_busy_frac: other,
            loadavg_1m: self.loadavg_max,
            cpu_mhz_min: self.mhz_min,
            cpu_mhz_max: self.mhz_max,
            busy,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const STAT: &str = "cpu  100 5 50 1000 10 2 3 40 0 0\ncpu0 50 2 25 500 5 1 1 20 0 0\n";
    const SELF: &str = "4242 (glperf agent (x)) R 1 2 3 4 5 6 7 8 9 10 70 20 0 0 20 0 9 0 100";

    #[test]
    fn counters_parse_from_proc_files() {
        let t = CpuTimes::parse(STAT, SELF).expect("parses");
        assert_eq!(t.total, 100 + 5 + 50 + 1000 + 10 + 2 + 3 + 40);
        assert_eq!(t.busy, 100 + 5 + 50 + 2 + 3);
        assert_eq!(t.steal, 40);
        assert_eq!(t.own, 90);
        assert!(CpuTimes::parse("intr 1", SELF).is_none());
        assert_eq!(parse_loadavg("1.25 0.80 0.50 2/300 999\n"), Some(1.25));
        assert_eq!(
            parse_cpu_mhz("cpu MHz\t\t: 2000.000\nx\ncpu MHz\t\t: 3000.000\n"),
            Some(2500.0)
        );
        assert_eq!(parse_cpu_mhz("processor: 0\n"), None);
    }

    #[test]
    fn other_processes_and_steal_flag_a_busy_scene() {
        let at = |total, busy, steal, own| {
            Some(CpuTimes {
                total,
                busy,
                steal,
                own,
            })
        };
        let mut quiet = LoadTotals::default();
        // 1000 ticks, 520 busy of which 500 were the agent's own: 2% other.
        quiet.add_stretch(at(0, 0, 0, 0), at(1000, 520, 5, 500));
        quiet.add_round(Some(1.0), None);
        let q = quiet.info().expect("read");
        assert!(!q.busy);
        assert!((q.other_busy_frac.expect("frac") - 0.02).abs() < 1e-12);

        let mut busy = LoadTotals::default();
        busy.add_stretch(at(0, 0, 0, 0), at(1000, 900, 0, 500));
        assert!(busy.info().expect("read").busy);
        let mut stolen = LoadTotals::default();
        stolen.add_stretch(at(0, 0, 0, 0), at(1000, 500, 200, 500));
        assert!(stolen.info().expect("read").busy);

        assert_eq!(LoadTotals::default().info(), None);
    }
}
