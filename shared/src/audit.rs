//! Error bars that audit themselves: of the runs of one GPU × driver × scene, how many have a
//! 95% interval that contains the group's median mean frame time. Honest intervals hold for
//! about 19 of 20 runs; far fewer means the agents' error bars are too narrow on that machine
//! (or the group mixes machines that are not alike), far more that they are wider than needed.

use serde::{Deserialize, Serialize};

/// Fewest runs in a group before it is audited: with fewer the median is too uncertain.
pub const MIN_AUDIT_RUNS: usize = 5;

/// The audit of one group.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct CiAudit {
    /// Runs in the group.
    pub runs: u32,
    /// Runs whose interval contains the group median.
    pub holding: u32,
}

impl CiAudit {
    /// "error bars hold for 9 of 10 runs".
    pub fn sentence(&self) -> String {
        format!("error bars hold for {} of {} runs", self.holding, self.runs)
    }

    pub fn fraction(&self) -> f64 {
        if self.runs == 0 {
            f64::NAN
        } else {
            f64::from(self.holding) / f64::from(self.runs)
        }
    }
}

/// Audits one group of `(mean, half-width)` pairs (ms); `None` below [`MIN_AUDIT_RUNS`] runs
/// or when a value is not finite.
pub fn audit(runs: &[(f64, f64)]) -> Option<CiAudit> {
    if runs.len() < MIN_AUDIT_RUNS || runs.iter().any(|(m, h)| !m.is_finite() || !h.is_finite()) {
        return None;
    }
    let mut means: Vec<f64> = runs.iter().map(|r| r.0).collect();
    means.sort_by(f64::total_cmp);
    let n = means.len();
    let median = if n % 2 == 1 {
        means[n / 2]
    } else {
        0.5 * (means[n / 2 - 1] + means[n / 2])
    };
    let holding = runs
        .iter()
        .filter(|(m, h)| (m - median).abs() <= *h)
        .count();
    Some(CiAudit {
        runs: u32::try_from(n).unwrap_or(u32::MAX),
        holding: u32::try_from(holding).unwrap_or(u32::MAX),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_the_intervals_that_hold_the_median() {
        // Sorted means 9.9 10.0 10.05 10.1 10.2 11.0: median 10.075.
        let runs = [
            (10.0, 0.5),   // 0.075 off, ±0.5: holds
            (10.2, 0.1),   // 0.125 off, ±0.1: misses
            (10.1, 0.05),  // 0.025 off: holds
            (11.0, 0.2),   // far off with a narrow bar: misses
            (9.9, 0.3),    // 0.175 off, ±0.3: holds
            (10.05, 0.01), // 0.025 off, ±0.01: misses
        ];
        let a = audit(&runs).expect("six runs");
        assert_eq!(a.runs, 6);
        assert_eq!(a.holding, 3, "{a:?}");
        assert_eq!(a.sentence(), "error bars hold for 3 of 6 runs");
        assert_eq!(audit(&runs[..4]), None);
        assert_eq!(audit(&[(f64::NAN, 1.0); 5]), None);
    }
}
