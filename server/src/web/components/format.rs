//! Number, date and ratio formatting, the same on every page.

use crate::stats::RatioCi;
pub use crate::web::charts::{fmt_percent, fmt_sig};

/// `2026-12-14` from an RFC 3339 timestamp.
pub fn day(ts: &str) -> &str {
    ts.get(..10).unwrap_or(ts)
}

/// `2026-12-14 18:36` from an RFC 3339 timestamp.
pub fn minute(ts: &str) -> String {
    match (ts.get(..10), ts.get(11..16)) {
        (Some(d), Some(t)) => format!("{d} {t}"),
        _ => ts.to_owned(),
    }
}

/// A number cell: three significant digits, or a dash.
pub fn num(v: Option<f64>) -> String {
    v.map(fmt_sig).unwrap_or_else(|| "–".to_owned())
}

/// `×1.79`, or a dash.
pub fn ratio_text(r: Option<f64>) -> String {
    match r {
        Some(r) => format!("×{}", fmt_sig(r)),
        None => "–".to_owned(),
    }
}

/// `95% CI 1.75–1.83`.
pub fn ci_text(r: &RatioCi) -> String {
    format!("95% CI {}–{}", fmt_sig(r.low), fmt_sig(r.high))
}

/// A ratio as a signed percentage change: `+5.1%`, `−3.0%`.
pub fn change_text(ratio: f64) -> String {
    let pct = (ratio - 1.0) * 100.0;
    let sign = if pct >= 0.0 { "+" } else { "−" };
    format!("{sign}{}%", fmt_sig(pct.abs()))
}

/// A count with its noun, singular for exactly one: `1 run`, `0 runs`, `2 runs`. Every count
/// a page writes before a noun goes through this (`noun` is the singular; the plural adds `s`).
pub fn count(n: impl std::fmt::Display, noun: &str) -> String {
    let n = n.to_string();
    if n == "1" {
        format!("1 {noun}")
    } else {
        format!("{n} {noun}s")
    }
}

/// A driver version for display: `–` when the runs named none.
pub fn driver(v: &str) -> &str {
    if v.is_empty() {
        "–"
    } else {
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_are_singular_only_for_one() {
        assert_eq!(count(1, "run"), "1 run");
        assert_eq!(count(0usize, "run"), "0 runs");
        assert_eq!(count(2i64, "GPU"), "2 GPUs");
        assert_eq!(count(11u64, "case"), "11 cases");
        assert_eq!(count(21, "run"), "21 runs");
    }

    #[test]
    fn ratios_and_changes_read_naturally() {
        assert_eq!(ratio_text(Some(94.0)), "×94.0");
        assert_eq!(ratio_text(None), "–");
        let r = RatioCi {
            ratio: 1.05,
            low: 1.031,
            high: 1.069,
        };
        assert_eq!(ci_text(&r), "95% CI 1.03–1.07");
        assert_eq!(change_text(1.05), "+5.00%");
        assert_eq!(change_text(0.97), "−3.00%");
        assert_eq!(minute("2026-12-14T18:36:12Z"), "2026-12-14 18:36");
        assert_eq!(driver(""), "–");
    }
}
