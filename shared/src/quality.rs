//! The quality sweep's Pareto front, computed on intervals.
//!
//! A point's cost is a measurement with an error; its image error (RMSE against a reference
//! rendered on the same GPU) is exact for that GPU. A point is dominated only when another is
//! better in image error *and* faster beyond both cost intervals; points whose costs cannot be
//! told apart both stay on the front. A front drawn from point estimates alone would crown
//! whichever of two equal points happened to be measured in a quiet moment.

use crate::run::QualityPoint;

/// Cost interval of a point, ms: `gpu_ms ± gpu_ms_ci95` (a point without an interval is exact).
pub fn cost_interval(p: &QualityPoint) -> (f64, f64) {
    let h = p.gpu_ms_ci95.unwrap_or(0.0).max(0.0);
    (p.gpu_ms - h, p.gpu_ms + h)
}

/// True when `q` dominates `p`: lower RMSE, and faster beyond both intervals.
pub fn dominates(q: &QualityPoint, p: &QualityPoint) -> bool {
    q.rmse < p.rmse && cost_interval(q).1 < cost_interval(p).0
}

/// For each point, whether it is on the front (dominated by none).
pub fn interval_front(points: &[QualityPoint]) -> Vec<bool> {
    points
        .iter()
        .map(|p| !points.iter().any(|q| dominates(q, p)))
        .collect()
}

/// True when `b`'s cost is not below `a`'s beyond their intervals (cost "grows" from a to b,
/// or the two cannot be told apart).
pub fn not_cheaper(a: &QualityPoint, b: &QualityPoint) -> bool {
    cost_interval(b).1 >= cost_interval(a).0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(rmse: f64, ms: f64, ci: f64) -> QualityPoint {
        QualityPoint {
            scene: 4,
            technique: "pom".into(),
            layers: Some(1),
            rmse,
            psnr_db: 0.0,
            ssim: 1.0,
            gpu_ms: ms,
            gpu_ms_ci95: Some(ci),
            on_front: None,
        }
    }

    #[test]
    fn only_points_beaten_beyond_the_intervals_leave_the_front() {
        let pts = [
            p(0.010, 1.0, 0.1),  // cheapest, worst
            p(0.005, 2.0, 0.1),  // better, costlier: on the front
            p(0.006, 2.05, 0.1), // worse than [1] but not slower beyond the CIs: stays
            p(0.007, 3.0, 0.1),  // worse and slower than [1] beyond the CIs: dominated
            p(0.001, 5.0, 0.5),
        ];
        assert_eq!(interval_front(&pts), [true, true, true, false, true]);
        // With exact costs [2] is dominated by [1].
        let exact: Vec<QualityPoint> = pts
            .iter()
            .map(|x| QualityPoint {
                gpu_ms_ci95: None,
                ..x.clone()
            })
            .collect();
        assert_eq!(interval_front(&exact), [true, true, false, false, true]);
        assert!(not_cheaper(&pts[1], &pts[2]) && not_cheaper(&pts[2], &pts[1]));
        assert!(!not_cheaper(&pts[3], &pts[0]));
    }
}
