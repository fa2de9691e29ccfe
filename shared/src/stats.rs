//! The one quantile rule of the project: linear interpolation between order statistics
//! (Hyndman–Fan type 7, numpy's and R's default). The agent's frame-time percentiles, the
//! server's summaries (kept incrementally by rank, see `server/src/db/ingest/`), its charts
//! and the benches all take quantiles through here, so a median means the same everywhere.

/// Where quantile `p` (clamped to [0, 1]) of `n` sorted values falls: the rank `lo` just below
/// it and the fraction of the way to rank `lo + 1`. `n` must be at least 1.
pub fn quantile_position(n: usize, p: f64) -> (usize, f64) {
    let h = n.saturating_sub(1) as f64 * p.clamp(0.0, 1.0);
    let lo = h.floor();
    (lo as usize, h - lo)
}

/// Quantile `p` of `sorted` (ascending); `None` when it is empty.
pub fn quantile(sorted: &[f64], p: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let (lo, frac) = quantile_position(sorted.len(), p);
    let at = sorted[lo];
    Some(match sorted.get(lo + 1) {
        Some(next) if frac > 0.0 => at + frac * (next - at),
        _ => at,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_type_7() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&v, 0.0), Some(1.0));
        assert_eq!(quantile(&v, 0.25), Some(1.75));
        assert_eq!(quantile(&v, 0.5), Some(2.5));
        assert_eq!(quantile(&v, 0.75), Some(3.25));
        assert_eq!(quantile(&v, 1.0), Some(4.0));
        assert!((quantile(&v, 0.99).expect("q") - 3.97).abs() < 1e-12);
        assert_eq!(quantile(&[7.0], 0.3), Some(7.0));
        assert_eq!(quantile(&[], 0.5), None);
        // The fraction scales the gap to the next value, whatever its size.
        assert_eq!(quantile(&[0.0, 10.0], 0.25), Some(2.5));
        assert_eq!(quantile(&[-4.0, 0.0, 100.0], 0.75), Some(50.0));
        // At an exact rank the value is taken as it is, never interpolated towards a neighbour
        // (an infinite one would give NaN).
        assert_eq!(quantile(&[1.0, f64::INFINITY], 0.0), Some(1.0));
        assert_eq!(quantile(&[1.0, 2.0, f64::INFINITY], 0.5), Some(2.0));
        // Out of range p is clamped, never an index past the end.
        assert_eq!(quantile(&v, 1.5), Some(4.0));
        assert_eq!(quantile(&v, -1.0), Some(1.0));
    }

    #[test]
    fn positions_split_rank_and_fraction() {
        assert_eq!(quantile_position(5, 0.5), (2, 0.0));
        assert_eq!(quantile_position(4, 0.5), (1, 0.5));
        assert_eq!(quantile_position(1, 0.9), (0, 0.0));
        let (lo, frac) = quantile_position(10, 0.25);
        assert_eq!(lo, 2);
        assert!((frac - 0.25).abs() < 1e-12);
    }
}
