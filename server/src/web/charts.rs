//! SVG charts drawn on the server, so every page works without JavaScript.
//!
//! Two kinds cover every page: a horizontal [`bar_chart`] (one bar per GPU, sorted, with error
//! bars and an "FPS · ms" label beside each bar, as in the thesis's chapter 6) and an
//! [`xy_chart`] (lines and points on linear or logarithmic axes: error against run time, image
//! error against cost, run history). No plotting crate is used: what we need is small, and
//! owning it lets the SVG carry the `data-*` attributes and `<title>` tooltips that tests and
//! the browser rely on. Colours come from CSS classes (`s0` … `s11`), never from inline styles,
//! because the Content-Security-Policy forbids inline styles.

use maud::{html, Markup};

/// Width of every chart's view box, in SVG user units (CSS scales it down on narrow screens).
pub const WIDTH: f64 = 820.0;
/// Height of one bar's row. The chart grows with the number of bars instead of squeezing them,
/// so 200 GPUs stay as legible as 2.
const ROW: f64 = 18.0;
/// Labels longer than this are cut with an ellipsis; the full text is in the bar's `<title>`.
pub const LABEL_CHARS: usize = 30;
/// Number of distinct series colours defined in `app.css`.
pub const PALETTE: usize = 12;

/// A "nice" step (1, 2 or 5 times a power of ten) near `raw`.
pub fn nice_step(raw: f64) -> f64 {
    if !raw.is_finite() || raw <= 0.0 {
        return 1.0;
    }
    let exp = raw.log10().floor();
    let base = 10f64.powf(exp);
    let f = raw / base;
    // Nearest of 1, 2, 5, 10 (on a log scale), so the tick count stays close to the target.
    let nice = if f < 1.5 {
        1.0
    } else if f < 3.0 {
        2.0
    } else if f < 7.0 {
        5.0
    } else {
        10.0
    };
    nice * base
}

/// Ticks of a linear axis covering `[min, max]`: about `target` multiples of a nice step, the
/// first at or below `min` and the last at or above `max`.
pub fn linear_ticks(min: f64, max: f64, target: usize) -> Vec<f64> {
    let (min, max) = if max > min {
        (min, max)
    } else if min == 0.0 {
        (0.0, 1.0)
    } else {
        // A single value: widen around it so it is not on the axis edge.
        (min - min.abs() * 0.5, max + max.abs() * 0.5)
    };
    let step = nice_step((max - min) / target.max(1) as f64);
    let first = (min / step).floor();
    let last = (max / step).ceil();
    let n = (last - first) as i64;
    (0..=n)
        // Rounding each tick to a multiple of the step keeps 0.30000000000000004 out of labels.
        .map(|i| round_to((first + i as f64) * step, step))
        .collect()
}

fn round_to(v: f64, step: f64) -> f64 {
    let decimals = (-step.log10().floor()).max(0.0) as i32 + 1;
    let p = 10f64.powi(decimals);
    (v * p).round() / p
}

/// Ticks of a logarithmic axis covering `[min, max]` (both > 0): every power of ten from the
/// decade at or below `min` to the one at or above `max`, plus 2× and 5× when the range spans
/// at most three decades (otherwise the axis would show only two to four labels).
pub fn log_ticks(min: f64, max: f64) -> Vec<f64> {
    let (min, max) = if min > 0.0 && max >= min {
        (min, max)
    } else {
        (1.0, 10.0)
    };
    let lo = min.log10().floor() as i32;
    let mut hi = max.log10().ceil() as i32;
    if hi == lo {
        hi += 1;
    }
    let dense = hi - lo <= 3;
    let mut ticks = Vec::new();
    for e in lo..=hi {
        let d = 10f64.powi(e);
        ticks.push(d);
        if dense && e < hi {
            ticks.push(2.0 * d);
            ticks.push(5.0 * d);
        }
    }
    ticks
}

/// Smallest gap between two tick labels, pixels.
const LABEL_GAP: f64 = 6.0;

/// Height of a tick label (11 px text), for labels stacked along a vertical axis.
const TICK_LABEL_H: f64 = 13.0;

/// Whether `v` is a power of ten (the labels a log axis must keep).
fn is_decade(v: f64) -> bool {
    v > 0.0 && (v.log10() - v.log10().round()).abs() < 1e-9
}

/// Which tick labels to draw so that none overlaps another. Each label is `(centre, extent)`
/// along its axis, in pixels; `preferred` ones (powers of ten on a log axis, where the 2× and
/// 5× labels crowd the top of each decade) are placed first, then the rest from the first tick
/// on, each only if it clears every label placed so far by [`LABEL_GAP`]. The grid keeps a line
/// for every tick; only the text is thinned.
pub fn shown_labels(labels: &[(f64, f64)], preferred: impl Fn(usize) -> bool) -> Vec<bool> {
    let mut shown = vec![false; labels.len()];
    let mut placed: Vec<(f64, f64)> = Vec::new();
    let order = (0..labels.len())
        .filter(|&i| preferred(i))
        .chain((0..labels.len()).filter(|&i| !preferred(i)));
    for i in order {
        let (at, extent) = labels[i];
        let clear = placed
            .iter()
            .all(|(p, e)| (at - p).abs() >= (extent + e) / 2.0 + LABEL_GAP);
        if clear {
            placed.push((at, extent));
            shown[i] = true;
        }
    }
    shown
}

/// Maps data values to pixels along one axis.
#[derive(Debug, Clone, Copy)]
pub struct Scale {
    pub min: f64,
    pub max: f64,
    pub log: bool,
    pub px0: f64,
    pub px1: f64,
}

impl Scale {
    pub fn map(&self, v: f64) -> f64 {
        let (a, b, v) = if self.log {
            (
                self.min.log10(),
                self.max.log10(),
                v.max(f64::MIN_POSITIVE).log10(),
            )
        } else {
            (self.min, self.max, v)
        };
        if b == a {
            return self.px0;
        }
        self.px0 + (v - a) / (b - a) * (self.px1 - self.px0)
    }
}

/// A number with about three significant digits, as labels show it: `2800`, `80.4`, `7.12`,
/// `0.812`.
pub fn fmt_sig(v: f64) -> String {
    if !v.is_finite() {
        return "–".to_owned();
    }
    if v == 0.0 {
        return "0".to_owned();
    }
    let digits = v.abs().log10().floor() as i32 + 1;
    let decimals = (3 - digits).clamp(0, 6) as usize;
    let s = format!("{:.*}", decimals, v);
    // 9.9996 rounds up to "10.000": one digit too many, so one decimal fewer.
    let rounded_up = s
        .parse::<f64>()
        .is_ok_and(|r| r.abs() >= 10f64.powi(digits));
    if rounded_up && decimals > 0 {
        format!("{:.*}", decimals - 1, v)
    } else {
        s
    }
}

/// A tick label: short, exact for nice numbers, scientific for very small or large ones.
pub fn fmt_tick(v: f64) -> String {
    if v == 0.0 {
        return "0".to_owned();
    }
    let a = v.abs();
    if !(1e-4..1e6).contains(&a) {
        return format!("{:e}", v);
    }
    let s = format!("{:.6}", v);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_owned()
}

/// A tick label for a fraction shown as a percentage (`0.01` → `1%`).
pub fn fmt_percent(v: f64) -> String {
    format!("{}%", fmt_tick(v * 100.0))
}

/// Cuts `s` to at most `max` characters (an ellipsis included); the second value says whether
/// it was cut.
pub fn truncate(s: &str, max: usize) -> (String, bool) {
    if s.chars().count() <= max {
        return (s.to_owned(), false);
    }
    let mut out: String = s.chars().take(max.saturating_sub(1)).collect();
    out.push('…');
    (out, true)
}

/// Coordinates in SVG are written with one decimal: enough on screen, and a 200-bar chart stays
/// small.
fn c(v: f64) -> String {
    format!("{:.1}", v)
}

/// One bar of a [`bar_chart`].
#[derive(Debug, Clone)]
pub struct Bar {
    /// Full label (e.g. the GPU's canonical name).
    pub label: String,
    /// Stable key written to `data-gpu` (e.g. the GPU's slug).
    pub key: String,
    /// Where the label links to, if anywhere.
    pub href: Option<String>,
    /// The bar's length (FPS).
    pub value: f64,
    /// Error bar, e.g. the interquartile range of FPS across runs.
    pub low: Option<f64>,
    pub high: Option<f64>,
    /// Drawn highlighted (the fastest GPU of the scene).
    pub marked: bool,
    /// Text written right of the bar (e.g. `1234 FPS · 0.81 ms`).
    pub note: String,
}

/// A horizontal bar chart, one row per bar, in the given order.
#[derive(Debug, Clone)]
pub struct BarChart {
    /// Unique on the page; used for `id` attributes.
    pub id: String,
    pub title: String,
    /// Label of the value axis, with its unit.
    pub axis_label: String,
    pub bars: Vec<Bar>,
    /// Text under the chart (e.g. what the error bars show).
    pub caption: Option<String>,
    /// Logarithmic value axis: bars start at the decade below the smallest value, so a GPU
    /// 100× slower than the leader still gets a visible bar. The axis label says which is shown.
    pub log: bool,
}

/// Ratio of the largest to the smallest positive bar value above which a page offers a log axis:
/// beyond ~30× the slow bars of a linear axis are a few pixels long.
pub const LOG_SPAN: f64 = 30.0;

impl BarChart {
    /// Largest over smallest positive value (1 when there are fewer than two).
    pub fn span(bars: &[Bar]) -> f64 {
        let vals = bars
            .iter()
            .map(|b| b.value)
            .filter(|v| v.is_finite() && *v > 0.0);
        let (lo, hi) = vals.fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
        if hi > 0.0 && lo.is_finite() {
            hi / lo
        } else {
            1.0
        }
    }
}

/// Approximate width of `s` in the chart's 11 px value font: generous, so text measured with it
/// always fits (digits and most letters are narrower).
pub fn text_width(s: &str) -> f64 {
    s.chars().count() as f64 * 6.4
}

impl Bar {
    /// A bar for a frame rate, labelled `FPS · ms per frame`.
    pub fn fps(label: &str, key: &str, href: Option<String>, fps: f64) -> Bar {
        Bar {
            label: label.to_owned(),
            key: key.to_owned(),
            href,
            value: fps,
            low: None,
            high: None,
            marked: false,
            note: fps_note(fps),
        }
    }
}

/// `1234 FPS · 0.810 ms`: frame rate with the frame time beside it.
pub fn fps_note(fps: f64) -> String {
    if fps > 0.0 {
        format!("{} FPS · {} ms", fmt_sig(fps), fmt_sig(1000.0 / fps))
    } else {
        "–".to_owned()
    }
}

/// Where the parts of a [`bar_chart`] go, in SVG units.
struct BarLayout {
    /// Right edge of the labels.
    label_w: f64,
    /// Top of the first row.
    top: f64,
    /// Plot area: from the labels to the room the notes need.
    plot_x0: f64,
    plot_x1: f64,
    plot_h: f64,
    height: f64,
}

impl BarLayout {
    fn new(chart: &BarChart) -> Self {
        let label_w = 215.0;
        // The notes (value, ratio, interval) are written right of the bars and must end inside
        // the view box: the plot gives up as much width as the longest note needs.
        let longest = chart
            .bars
            .iter()
            .map(|b| text_width(&b.note) + if b.marked { 14.0 } else { 0.0 })
            .fold(0.0f64, f64::max);
        let note_w = (longest + 12.0).clamp(150.0, 380.0);
        let top = 34.0;
        let axis_h = 44.0;
        let plot_h = (chart.bars.len().max(1) as f64) * ROW;
        BarLayout {
            label_w,
            top,
            plot_x0: label_w + 8.0,
            plot_x1: WIDTH - note_w,
            plot_h,
            height: top + plot_h + axis_h,
        }
    }
}

/// The value axis of a bar chart: its ticks and scale. Linear from 0 to the largest value or
/// interval end, or (with `log` and some positive value) logarithmic from the decade below the
/// smallest.
fn bar_scale(chart: &BarChart, px0: f64, px1: f64) -> (Vec<f64>, Scale) {
    let max = chart
        .bars
        .iter()
        .map(|b| b.high.unwrap_or(b.value).max(b.value))
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max);
    let min = chart
        .bars
        .iter()
        .map(|b| b.low.unwrap_or(b.value).min(b.value))
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold(f64::INFINITY, f64::min);
    let log = chart.log && min.is_finite();
    let ticks = if log {
        log_ticks(min, max)
    } else {
        linear_ticks(0.0, if max > 0.0 { max } else { 1.0 }, 5)
    };
    let scale = Scale {
        min: if log { ticks[0] } else { 0.0 },
        max: ticks.last().copied().unwrap_or(1.0),
        log,
        px0,
        px1,
    };
    (ticks, scale)
}

/// Each tick's position and label along `scale`, and whether its label is drawn (labels that
/// would overlap are thinned, see [`shown_labels`]); `extent` is a label's size along the axis.
fn axis_labels(
    ticks: &[f64],
    scale: &Scale,
    label: impl Fn(f64) -> String,
    extent: impl Fn(&str) -> f64,
) -> (Vec<(f64, String)>, Vec<bool>) {
    let labels: Vec<(f64, String)> = ticks.iter().map(|t| (scale.map(*t), label(*t))).collect();
    let shown = shown_labels(
        &labels
            .iter()
            .map(|(at, l)| (*at, extent(l)))
            .collect::<Vec<_>>(),
        |i| scale.log && is_decade(ticks[i]),
    );
    (labels, shown)
}

/// The grid, the tick labels, the two axis lines and the axis label of a bar chart.
fn bar_axes(l: &BarLayout, labels: &[(f64, String)], shown: &[bool], axis_label: &str) -> Markup {
    let (top, plot_h, plot_x0, plot_x1) = (l.top, l.plot_h, l.plot_x0, l.plot_x1);
    html! {
        // Grid and ticks first so bars are drawn over them.
        @for ((x, label), show) in labels.iter().zip(shown) {
            line.grid x1=(c(*x)) x2=(c(*x)) y1=(c(top)) y2=(c(top + plot_h)) {}
            @if *show {
                text.tick x=(c(*x)) y=(c(top + plot_h + 16.0)) text-anchor="middle" { (label) }
            }
        }
        line.axis x1=(c(plot_x0)) x2=(c(plot_x1)) y1=(c(top + plot_h)) y2=(c(top + plot_h)) {}
        line.axis x1=(c(plot_x0)) x2=(c(plot_x0)) y1=(c(top)) y2=(c(top + plot_h)) {}
        text.axis-label x=(c((plot_x0 + plot_x1) / 2.0)) y=(c(l.height - 6.0)) text-anchor="middle" { (axis_label) }
    }
}

/// Row `i` of a bar chart: its label (a link with `href`), bar, error bar and note.
fn bar_row(i: usize, bar: &Bar, l: &BarLayout, scale: &Scale) -> Markup {
    let y = l.top + i as f64 * ROW;
    let x_end = if scale.log {
        scale.map(bar.value.max(scale.min))
    } else {
        scale.map(bar.value.max(0.0))
    };
    let (short, _) = truncate(&bar.label, LABEL_CHARS);
    let label_w = l.label_w;
    html! {
        g.row {
            title { (bar.label) ": " (bar.note) }
            @if let Some(href) = &bar.href {
                a href=(href) {
                    text.label x=(c(label_w)) y=(c(y + 12.5)) text-anchor="end" { (short) }
                }
            } @else {
                text.label x=(c(label_w)) y=(c(y + 12.5)) text-anchor="end" { (short) }
            }
            rect.bar.marked[bar.marked] x=(c(l.plot_x0)) y=(c(y + 3.0)) width=(c((x_end - l.plot_x0).max(0.0)))
                height=(c(ROW - 6.0)) data-gpu=(bar.key) data-fps=(bar.value) {}
            @if let (Some(lo), Some(hi)) = (bar.low, bar.high) {
                @if hi > lo && lo.is_finite() && hi.is_finite() {
                    @let (xl, xh, ym) = (scale.map(lo.max(scale.min)), scale.map(hi), y + ROW / 2.0);
                    path.errbar d={ "M" (c(xl)) " " (c(ym)) "H" (c(xh))
                        "M" (c(xl)) " " (c(ym - 4.0)) "V" (c(ym + 4.0))
                        "M" (c(xh)) " " (c(ym - 4.0)) "V" (c(ym + 4.0)) } {}
                }
            }
            @let note_x = bar.high.map(|h| scale.map(h)).unwrap_or(x_end).max(x_end) + 5.0;
            text.value x=(c(note_x)) y=(c(y + 12.5)) {
                (bar.note) @if bar.marked { " ★" }
            }
        }
    }
}

/// Draws a horizontal bar chart. Each bar is a `<rect class="bar">` with `data-gpu` and
/// `data-fps`, so tests (and the browser test after JavaScript ran) can count and read them.
pub fn bar_chart(chart: &BarChart) -> Markup {
    let l = BarLayout::new(chart);
    let (ticks, scale) = bar_scale(chart, l.plot_x0, l.plot_x1);
    let axis_label = format!(
        "{} — {} scale",
        chart.axis_label,
        if scale.log { "log" } else { "linear" }
    );
    let (labels, shown) = axis_labels(&ticks, &scale, fmt_tick, text_width);
    let title_id = format!("{}-title", chart.id);
    let height = l.height;
    html! {
        figure.chart-figure {
            svg.chart.bar-chart id=(chart.id) xmlns="http://www.w3.org/2000/svg"
                viewBox={ "0 0 " (c(WIDTH)) " " (c(height)) } width=(c(WIDTH)) height=(c(height))
                role="img" aria-labelledby=(title_id) data-bars=(chart.bars.len())
                data-scale=(if scale.log { "log" } else { "linear" }) {
                title id=(title_id) { (chart.title) }
                text.chart-title x="4" y="20" { (chart.title) }
                (bar_axes(&l, &labels, &shown, &axis_label))
                @if chart.bars.is_empty() {
                    text.empty x=(c((l.plot_x0 + l.plot_x1) / 2.0)) y=(c(l.top + ROW * 0.7)) text-anchor="middle" { "no results" }
                }
                @for (i, bar) in chart.bars.iter().enumerate() {
                    (bar_row(i, bar, &l, &scale))
                }
            }
            @if let Some(caption) = &chart.caption {
                figcaption { (caption) }
            }
        }
    }
}

/// One axis of an [`xy_chart`].
#[derive(Debug, Clone, Copy)]
pub struct Axis<'a> {
    pub label: &'a str,
    pub log: bool,
    /// Start a linear axis at zero even if the data do not.
    pub zero: bool,
    /// Values are seconds since the Unix epoch: ticks fall on minutes, hours, days or weeks
    /// and are labelled as dates (`fmt` is not used).
    pub time: bool,
    pub fmt: fn(f64) -> String,
}

impl<'a> Axis<'a> {
    pub fn linear(label: &'a str) -> Self {
        Axis {
            label,
            log: false,
            zero: false,
            time: false,
            fmt: fmt_tick,
        }
    }
    pub fn log(label: &'a str) -> Self {
        Axis {
            log: true,
            ..Axis::linear(label)
        }
    }
    pub fn time(label: &'a str) -> Self {
        Axis {
            time: true,
            ..Axis::linear(label)
        }
    }
    /// The label of tick `v` on this axis, whose ticks are `step` apart.
    fn tick_label(&self, v: f64, step: f64) -> String {
        if self.time {
            fmt_time(v, step)
        } else {
            (self.fmt)(v)
        }
    }
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mark {
    /// Points joined by a line, with a dot on each point.
    Line,
    /// Points only.
    Points,
    /// A dashed reference line (e.g. the 1/√t guide); drawn grey, no dots.
    Guide,
    /// A thick highlight line under other series (e.g. the Pareto front), with ringed points.
    Front,
}

/// One series of an [`xy_chart`].
#[derive(Debug, Clone)]
pub struct Series {
    pub name: String,
    /// Written to `data-series` (e.g. a GPU slug or a scene number).
    pub key: String,
    pub mark: Mark,
    pub points: Vec<(f64, f64)>,
    /// Tooltip per point (may be empty: then `name: x, y`).
    pub labels: Vec<String>,
    /// Half-width of each point's interval along x (e.g. a cost's 95% CI), drawn as a
    /// horizontal error bar; empty or 0 for none.
    pub x_err: Vec<f64>,
}

impl Series {
    pub fn new(name: impl Into<String>, key: impl Into<String>, mark: Mark) -> Self {
        Series {
            name: name.into(),
            key: key.into(),
            mark,
            points: Vec::new(),
            labels: Vec::new(),
            x_err: Vec::new(),
        }
    }
}

/// A chart of lines and points on two axes, with a legend below it.
#[derive(Debug, Clone)]
pub struct XyChart<'a> {
    pub id: String,
    pub title: String,
    pub x: Axis<'a>,
    pub y: Axis<'a>,
    pub series: Vec<Series>,
    pub caption: Option<String>,
}

/// The axis range, its ticks and the step between them.
fn domain(values: impl Iterator<Item = f64>, axis: &Axis) -> (f64, f64, Vec<f64>, f64) {
    let vals: Vec<f64> = values
        .filter(|v| v.is_finite() && (!axis.log || *v > 0.0))
        .collect();
    let mut lo = vals.iter().copied().fold(f64::INFINITY, f64::min);
    let mut hi = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if vals.is_empty() {
        (lo, hi) = if axis.log { (1.0, 10.0) } else { (0.0, 1.0) };
    }
    let ticks = if axis.time {
        time_ticks(lo, hi).0
    } else if axis.log {
        log_ticks(lo, hi)
    } else {
        if axis.zero {
            lo = lo.min(0.0);
        }
        linear_ticks(lo, hi, 5)
    };
    let (a, b) = (ticks[0], ticks[ticks.len() - 1]);
    let step = if ticks.len() > 1 {
        ticks[1] - ticks[0]
    } else {
        1.0
    };
    (a, b, ticks, step)
}

/// Tick steps of a time axis, seconds: a minute up to a year.
const TIME_STEPS: [f64; 15] = [
    60.0, 300.0, 900.0, 1800.0, 3600.0, 10800.0, 21600.0, 43200.0, 86400.0, 172800.0, 604800.0,
    1209600.0, 2592000.0, 7776000.0, 31536000.0,
];

/// Ticks of a time axis over `[min, max]` (seconds since the epoch): multiples of the smallest
/// step from [`TIME_STEPS`] that gives at most six intervals. Returns the ticks and the step.
pub fn time_ticks(min: f64, max: f64) -> (Vec<f64>, f64) {
    let (min, max) = if max > min {
        (min, max)
    } else {
        (min - 3600.0, min + 3600.0)
    };
    let step = TIME_STEPS
        .iter()
        .copied()
        .find(|s| (max - min) / s <= 6.0)
        .unwrap_or_else(|| ((max - min) / 6.0 / 31536000.0).ceil() * 31536000.0);
    let first = (min / step).floor() as i64;
    let last = (max / step).ceil() as i64;
    ((first..=last).map(|i| i as f64 * step).collect(), step)
}

/// A time tick: date and time when ticks are less than a day apart, else the date.
pub fn fmt_time(v: f64, step: f64) -> String {
    let Some(t) = chrono::DateTime::from_timestamp(v as i64, 0) else {
        return String::new();
    };
    if step < 86400.0 {
        t.format("%m-%d %H:%M").to_string()
    } else {
        t.format("%Y-%m-%d").to_string()
    }
}

/// Where the parts of an [`xy_chart`] go, in SVG units: the plot runs from `x0` to `x1` and
/// from `y0` (bottom) up to `y1`, the legend below the x axis in `cols` columns.
struct XyLayout {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    axis_h: f64,
    legend_col: f64,
    cols: usize,
    height: f64,
}

impl XyLayout {
    fn new(series: usize) -> Self {
        let left = 70.0;
        // Room for half of the last x tick label.
        let right = 45.0;
        let top = 34.0;
        let plot_h = 300.0;
        let axis_h = 48.0;
        let legend_col = 200.0;
        let cols = (((WIDTH - left - right) / legend_col).floor() as usize).max(1);
        let legend_rows = series.div_ceil(cols);
        let legend_h = legend_rows as f64 * 18.0 + 8.0;
        XyLayout {
            x0: left,
            x1: WIDTH - right,
            y0: top + plot_h,
            y1: top,
            axis_h,
            legend_col,
            cols,
            height: top + plot_h + axis_h + legend_h,
        }
    }
}

/// One axis of an xy chart as drawn: its scale, its ticks and their step.
struct AxisScale {
    scale: Scale,
    ticks: Vec<f64>,
    step: f64,
}

impl AxisScale {
    /// The axis over `values` (see [`domain`]), from pixel `px0` to `px1`.
    fn new(values: impl Iterator<Item = f64>, axis: &Axis, px0: f64, px1: f64) -> Self {
        let (min, max, ticks, step) = domain(values, axis);
        AxisScale {
            scale: Scale {
                min,
                max,
                log: axis.log,
                px0,
                px1,
            },
            ticks,
            step,
        }
    }
}

/// The grid, tick labels, axis lines and axis labels of an xy chart.
fn xy_axes(chart: &XyChart, l: &XyLayout, sx: &AxisScale, sy: &AxisScale) -> Markup {
    let (xlabels, xshown) = axis_labels(
        &sx.ticks,
        &sx.scale,
        |t| chart.x.tick_label(t, sx.step),
        text_width,
    );
    let (ylabels, yshown) = axis_labels(
        &sy.ticks,
        &sy.scale,
        |t| chart.y.tick_label(t, sy.step),
        |_| TICK_LABEL_H,
    );
    let (x0, x1, y0, y1) = (l.x0, l.x1, l.y0, l.y1);
    html! {
        @for ((x, label), show) in xlabels.iter().zip(&xshown) {
            line.grid x1=(c(*x)) x2=(c(*x)) y1=(c(y1)) y2=(c(y0)) {}
            @if *show {
                text.tick x=(c(*x)) y=(c(y0 + 16.0)) text-anchor="middle" { (label) }
            }
        }
        @for ((y, label), show) in ylabels.iter().zip(&yshown) {
            line.grid x1=(c(x0)) x2=(c(x1)) y1=(c(*y)) y2=(c(*y)) {}
            @if *show {
                text.tick x=(c(x0 - 6.0)) y=(c(*y + 4.0)) text-anchor="end" { (label) }
            }
        }
        line.axis x1=(c(x0)) x2=(c(x1)) y1=(c(y0)) y2=(c(y0)) {}
        line.axis x1=(c(x0)) x2=(c(x0)) y1=(c(y0)) y2=(c(y1)) {}
        text.axis-label x=(c((x0 + x1) / 2.0)) y=(c(y0 + 38.0)) text-anchor="middle" { (chart.x.label) }
        text.axis-label transform={ "translate(16 " (c((y0 + y1) / 2.0)) ") rotate(-90)" } text-anchor="middle" { (chart.y.label) }
    }
}

/// Series `i` of an xy chart: its line, its x error bars and its points, each point with its
/// tooltip. Points that a log axis cannot show, or that are not finite, are left out.
fn xy_series(chart: &XyChart, i: usize, sx: &AxisScale, sy: &AxisScale) -> Markup {
    let s = &chart.series[i];
    let visible = |p: &(f64, f64)| {
        p.0.is_finite()
            && p.1.is_finite()
            && (!chart.x.log || p.0 > 0.0)
            && (!chart.y.log || p.1 > 0.0)
    };
    let (xs, ys) = (&sx.scale, &sy.scale);
    let pts: Vec<(usize, &(f64, f64))> = s
        .points
        .iter()
        .enumerate()
        .filter(|(_, p)| visible(p))
        .collect();
    html! {
        g class=(series_class(i, s.mark)) data-series=(s.key) {
            title { (s.name) }
            @if s.mark != Mark::Points && pts.len() > 1 {
                path.line data-series=(s.key) d=(path_d(pts.iter().map(|(_, p)| (xs.map(p.0), ys.map(p.1))))) {}
            }
            @for (j, p) in &pts {
                @if let Some(e) = s.x_err.get(*j).filter(|e| e.is_finite() && **e > 0.0) {
                    @let lo = xs.map((p.0 - e).max(xs.min));
                    line.err data-series=(s.key) x1=(c(lo)) x2=(c(xs.map((p.0 + e).min(xs.max)))) y1=(c(ys.map(p.1))) y2=(c(ys.map(p.1))) {}
                }
            }
            @if s.mark != Mark::Guide {
                @for (j, p) in &pts {
                    circle.pt cx=(c(xs.map(p.0))) cy=(c(ys.map(p.1))) r=(match s.mark { Mark::Front => "6.5", Mark::Points => "4.5", _ => "3" })
                        data-series=(s.key) data-x=(p.0) data-y=(p.1) {
                        title {
                            @if let Some(l) = s.labels.get(*j) { (l) }
                            @else { (s.name) ": " (chart.x.tick_label(p.0, sx.step)) ", " (chart.y.tick_label(p.1, sy.step)) }
                        }
                    }
                }
            }
        }
    }
}

/// The legend of an xy chart: a swatch and the (shortened) name of each series.
fn xy_legend(series: &[Series], l: &XyLayout) -> Markup {
    html! {
        @for (i, s) in series.iter().enumerate() {
            @let lx = l.x0 + (i % l.cols) as f64 * l.legend_col;
            @let ly = l.y0 + l.axis_h + 8.0 + (i / l.cols) as f64 * 18.0;
            @let (short, _) = truncate(&s.name, 26);
            g class=(series_class(i, s.mark)) {
                title { (s.name) }
                line.legend-swatch x1=(c(lx)) x2=(c(lx + 18.0)) y1=(c(ly)) y2=(c(ly)) {}
                text.legend x=(c(lx + 24.0)) y=(c(ly + 4.0)) { (short) }
            }
        }
    }
}

/// Draws lines and points. Each point is a `<circle class="pt">` with `data-series`, `data-x`
/// and `data-y`; each line a `<path class="line">` with `data-series`.
pub fn xy_chart(chart: &XyChart) -> Markup {
    let l = XyLayout::new(chart.series.len());
    let all = || chart.series.iter().flat_map(|s| s.points.iter());
    let sx = AxisScale::new(all().map(|p| p.0), &chart.x, l.x0, l.x1);
    let sy = AxisScale::new(all().map(|p| p.1), &chart.y, l.y0, l.y1);
    let title_id = format!("{}-title", chart.id);
    // Guides and fronts are drawn first so data lines lie on top of them.
    let mut order: Vec<usize> = (0..chart.series.len()).collect();
    order.sort_by_key(|&i| match chart.series[i].mark {
        Mark::Guide | Mark::Front => 0,
        _ => 1,
    });
    let height = l.height;
    html! {
        figure.chart-figure {
            svg.chart.xy-chart id=(chart.id) xmlns="http://www.w3.org/2000/svg"
                viewBox={ "0 0 " (c(WIDTH)) " " (c(height)) } width=(c(WIDTH)) height=(c(height))
                role="img" aria-labelledby=(title_id) data-series-count=(chart.series.len()) {
                title id=(title_id) { (chart.title) }
                text.chart-title x="4" y="20" { (chart.title) }
                (xy_axes(chart, &l, &sx, &sy))
                @if chart.series.iter().all(|s| s.points.is_empty()) {
                    text.empty x=(c((l.x0 + l.x1) / 2.0)) y=(c((l.y0 + l.y1) / 2.0)) text-anchor="middle" { "no data" }
                }
                @for i in &order {
                    (xy_series(chart, *i, &sx, &sy))
                }
                (xy_legend(&chart.series, &l))
            }
            @if let Some(caption) = &chart.caption {
                figcaption { (caption) }
            }
        }
    }
}

fn series_class(i: usize, mark: Mark) -> String {
    match mark {
        Mark::Guide => "series guide".to_owned(),
        Mark::Front => "series front".to_owned(),
        Mark::Points => format!("series points s{}", i % PALETTE),
        Mark::Line => format!("series s{}", i % PALETTE),
    }
}

fn path_d(points: impl Iterator<Item = (f64, f64)>) -> String {
    let mut d = String::new();
    for (i, (x, y)) in points.enumerate() {
        d.push(if i == 0 { 'M' } else { 'L' });
        d.push_str(&c(x));
        d.push(' ');
        d.push_str(&c(y));
    }
    d
}

/// Indices of the points on the lower-left Pareto front (no other point is both cheaper and
/// better): sorted by cost, each kept point has a strictly lower error than every cheaper one.
/// Points are `(cost, error)`.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].0.is_finite() && points[i].1.is_finite())
        .collect();
    idx.sort_by(|&a, &b| {
        points[a]
            .0
            .total_cmp(&points[b].0)
            .then(points[a].1.total_cmp(&points[b].1))
    });
    let mut best = f64::INFINITY;
    let mut front = Vec::new();
    for i in idx {
        if points[i].1 < best {
            best = points[i].1;
            front.push(i);
        }
    }
    front
}

/// The one quantile definition ([`crate::stats::quantile`]), here for the charts' callers.
pub use crate::stats::quantile;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_steps_are_one_two_five() {
        assert_eq!(nice_step(0.8), 1.0);
        assert_eq!(nice_step(1.3), 1.0);
        assert_eq!(nice_step(1.6), 2.0);
        assert_eq!(nice_step(3.0), 5.0);
        assert_eq!(nice_step(7.0), 10.0);
        assert_eq!(nice_step(450.0), 500.0);
        assert!((nice_step(0.013) - 0.01).abs() < 1e-12);
        assert!((nice_step(0.017) - 0.02).abs() < 1e-12);
        assert_eq!(nice_step(-1.0), 1.0);
    }

    #[test]
    fn linear_ticks_cover_the_range_with_nice_steps() {
        assert_eq!(
            linear_ticks(0.0, 97.0, 5),
            vec![0.0, 20.0, 40.0, 60.0, 80.0, 100.0]
        );
        assert_eq!(
            linear_ticks(0.0, 2800.0, 5),
            vec![0.0, 500.0, 1000.0, 1500.0, 2000.0, 2500.0, 3000.0]
        );
        let t = linear_ticks(0.1, 0.7, 5);
        assert_eq!(t, vec![0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]);
        // One value: the axis is widened around it instead of collapsing.
        let t = linear_ticks(5.0, 5.0, 5);
        assert!(t[0] < 5.0 && *t.last().unwrap() > 5.0, "{t:?}");
        // All zero.
        assert_eq!(linear_ticks(0.0, 0.0, 5).last(), Some(&1.0));
    }

    #[test]
    fn log_ticks_are_decades_and_dense_when_the_range_is_short() {
        assert_eq!(
            log_ticks(0.003, 0.2),
            vec![0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0]
        );
        assert_eq!(
            log_ticks(0.5, 3000.0),
            vec![0.1, 1.0, 10.0, 100.0, 1000.0, 10000.0]
        );
        // Exactly a power of ten still gets a decade above it.
        assert_eq!(log_ticks(10.0, 10.0), vec![10.0, 20.0, 50.0, 100.0]);
        // Non-positive input falls back to one decade.
        assert_eq!(log_ticks(0.0, -1.0)[0], 1.0);
    }

    #[test]
    fn time_ticks_fall_on_round_times() {
        let day = 86400.0;
        let t0 = 20_000.0 * day; // 2024-10-04 00:00 UTC
        let (ticks, step) = time_ticks(t0 + 3600.0, t0 + 3.0 * 3600.0);
        assert_eq!(step, 1800.0);
        assert_eq!(ticks.first(), Some(&(t0 + 3600.0)));
        assert_eq!(ticks.len(), 5);
        assert_eq!(fmt_time(ticks[1], step), "10-04 01:30");
        let (ticks, step) = time_ticks(t0, t0 + 20.0 * day);
        assert_eq!(step, 7.0 * day);
        assert!(ticks[0] <= t0 && *ticks.last().unwrap() >= t0 + 20.0 * day);
        assert_eq!(fmt_time(t0, step), "2024-10-04");
        // One instant: an hour either side.
        let (ticks, _) = time_ticks(t0, t0);
        assert!(ticks[0] < t0 && *ticks.last().unwrap() > t0);
        // Decades: whole years.
        let (_, step) = time_ticks(0.0, 40.0 * 365.0 * day);
        assert!(step >= 365.0 * day && step % (365.0 * day) == 0.0);
    }

    #[test]
    fn scales_map_linearly_and_logarithmically() {
        let s = Scale {
            min: 0.0,
            max: 100.0,
            log: false,
            px0: 10.0,
            px1: 110.0,
        };
        assert_eq!(s.map(0.0), 10.0);
        assert_eq!(s.map(50.0), 60.0);
        assert_eq!(s.map(100.0), 110.0);
        let s = Scale {
            min: 0.01,
            max: 1.0,
            log: true,
            px0: 300.0,
            px1: 0.0,
        };
        assert!((s.map(0.01) - 300.0).abs() < 1e-9);
        assert!((s.map(0.1) - 150.0).abs() < 1e-9);
        assert!((s.map(1.0) - 0.0).abs() < 1e-9);
        // Zero on a log axis goes far below the axis rather than producing NaN.
        assert!(s.map(0.0).is_finite());
        let flat = Scale {
            min: 1.0,
            max: 1.0,
            log: false,
            px0: 5.0,
            px1: 9.0,
        };
        assert_eq!(flat.map(1.0), 5.0);
    }

    #[test]
    fn numbers_have_three_significant_digits() {
        assert_eq!(fmt_sig(2800.0), "2800");
        assert_eq!(fmt_sig(1234.56), "1235");
        assert_eq!(fmt_sig(80.44), "80.4");
        assert_eq!(fmt_sig(7.123), "7.12");
        assert_eq!(fmt_sig(0.8123), "0.812");
        assert_eq!(fmt_sig(0.0), "0");
        assert_eq!(fmt_sig(f64::NAN), "–");
        assert_eq!(fmt_sig(9.9996), "10.0");
        assert_eq!(fmt_sig(99.97), "100");
        assert_eq!(fmt_sig(-0.99999), "-1.00");
        assert_eq!(fmt_tick(0.001), "0.001");
        assert_eq!(fmt_tick(1000.0), "1000");
        assert_eq!(fmt_tick(2.5), "2.5");
        assert_eq!(fmt_tick(1e-6), "1e-6");
        assert_eq!(fmt_percent(0.05), "5%");
        assert_eq!(fps_note(2000.0), "2000 FPS · 0.500 ms");
    }

    #[test]
    fn truncation_keeps_short_labels_and_cuts_long_ones() {
        assert_eq!(truncate("GTX 480", 10), ("GTX 480".to_owned(), false));
        let (s, cut) = truncate("AMD Radeon RX 6800 XT (radeonsi, navi21)", 12);
        assert!(cut);
        assert_eq!(s.chars().count(), 12);
        assert!(s.ends_with('…'));
        // Multi-byte characters are counted as characters, never split.
        assert_eq!(truncate("ěščřžýáíé", 4).0, "ěšč…");
    }

    #[test]
    fn pareto_front_keeps_only_undominated_points() {
        let pts = [
            (1.0, 0.5),
            (2.0, 0.3),
            (2.5, 0.4),
            (3.0, 0.1),
            (4.0, 0.1),
            (0.5, 0.9),
        ];
        assert_eq!(pareto_front(&pts), vec![5, 0, 1, 3]);
        assert!(pareto_front(&[]).is_empty());
        assert_eq!(pareto_front(&[(1.0, f64::NAN), (2.0, 1.0)]), vec![1]);
    }

    fn bars(n: usize) -> BarChart {
        BarChart {
            id: "c".into(),
            title: "Scene 1".into(),
            axis_label: "FPS".into(),
            bars: (0..n)
                .map(|i| {
                    let mut b = Bar::fps(
                        &format!("GPU number {i} with a rather long marketing name"),
                        &format!("gpu-{i}"),
                        None,
                        100.0 + i as f64,
                    );
                    b.low = Some(90.0 + i as f64);
                    b.high = Some(110.0 + i as f64);
                    b
                })
                .collect(),
            caption: None,
            log: false,
        }
    }

    #[test]
    fn bar_chart_has_one_bar_per_entry_and_grows_with_them() {
        let one = bar_chart(&bars(1)).into_string();
        let many = bar_chart(&bars(200)).into_string();
        assert_eq!(one.matches("class=\"bar\"").count(), 1);
        assert_eq!(many.matches("class=\"bar\"").count(), 200);
        assert_eq!(many.matches("data-gpu=\"gpu-199\"").count(), 1);
        let height = |s: &str| -> f64 {
            let i = s.find("height=\"").unwrap() + 8;
            s[i..].split('"').next().unwrap().parse().unwrap()
        };
        let (h1, h200) = (height(&one), height(&many));
        assert!(h200 > h1 + 199.0 * 17.0, "{h1} {h200}");
        // Labels are cut, full names stay in the tooltip.
        assert!(many.contains("GPU number 7 with a rather long marketing name: 107 FPS"));
        assert!(many.contains("GPU number 7 with a rather lo…"));
        // Error bars are drawn.
        assert_eq!(many.matches("class=\"errbar\"").count(), 200);
    }

    #[test]
    fn bar_lengths_are_proportional_to_values() {
        let chart = BarChart {
            id: "c".into(),
            title: "t".into(),
            axis_label: "FPS".into(),
            bars: vec![
                Bar::fps("a", "a", None, 50.0),
                Bar::fps("b", "b", None, 100.0),
            ],
            caption: None,
            log: false,
        };
        let s = bar_chart(&chart).into_string();
        let widths: Vec<f64> = s
            .match_indices("class=\"bar\"")
            .map(|(i, _)| {
                let rest = &s[i..];
                let j = rest.find("width=\"").unwrap() + 7;
                rest[j..].split('"').next().unwrap().parse().unwrap()
            })
            .collect();
        assert_eq!(widths.len(), 2);
        assert!((widths[1] / widths[0] - 2.0).abs() < 0.01, "{widths:?}");
    }

    /// Every `<text class="value">` of a bar chart ends inside the view box.
    fn notes_fit(svg: &str) {
        for part in svg.split("<text class=\"value\" x=\"").skip(1) {
            let x: f64 = part.split('"').next().expect("x").parse().expect("number");
            let text = part
                .split('>')
                .nth(1)
                .expect("text")
                .split('<')
                .next()
                .expect("text");
            assert!(
                x + text_width(text) <= WIDTH,
                "{x} + {text:?} leaves the chart"
            );
        }
    }

    #[test]
    fn long_notes_stay_inside_the_chart_and_log_axes_show_slow_bars() {
        let mut chart = bars(3);
        chart.bars[0].value = 5000.0;
        chart.bars[0].high = Some(5100.0);
        chart.bars[1].note = "2800 FPS · 0.357 ms (×94.0, 95% CI 93.1–95.0)".to_owned();
        chart.bars[1].value = 2800.0;
        chart.bars[2].value = 10.0;
        chart.bars[2].low = Some(9.0);
        chart.bars[2].high = Some(11.0);
        let linear = bar_chart(&chart).into_string();
        notes_fit(&linear);
        assert!(linear.contains("linear scale") && linear.contains("data-scale=\"linear\""));
        assert!(BarChart::span(&chart.bars) > LOG_SPAN);
        chart.log = true;
        let log = bar_chart(&chart).into_string();
        notes_fit(&log);
        assert!(log.contains("log scale") && log.contains("data-scale=\"log\""));
        let width = |s: &str, gpu: &str| -> f64 {
            let at = s.find(&format!("data-gpu=\"{gpu}\"")).expect("bar");
            let head = &s[..at];
            let w = head.rfind("width=\"").expect("width") + 7;
            head[w..]
                .split('"')
                .next()
                .expect("w")
                .parse()
                .expect("num")
        };
        // The 500× slower bar is a sliver on the linear axis, a real bar on the log one.
        assert!(width(&linear, "gpu-2") < 2.0, "{}", width(&linear, "gpu-2"));
        assert!(width(&log, "gpu-2") > 50.0, "{}", width(&log, "gpu-2"));
    }

    /// (x, label) of every `text.tick` in `svg`.
    fn tick_texts(svg: &str) -> Vec<(f64, String)> {
        svg.split("<text class=\"tick\" x=\"")
            .skip(1)
            .map(|t| {
                let x = t.split('"').next().expect("x").parse().expect("num");
                let label = t
                    .split('>')
                    .nth(1)
                    .expect("text")
                    .split('<')
                    .next()
                    .expect("label");
                (x, label.to_owned())
            })
            .collect()
    }

    #[test]
    fn tick_labels_never_overlap_and_log_axes_keep_every_decade() {
        let mut chart = bars(3);
        // Three decades: 1-2-5 ticks, whose labels crowd the top of each decade.
        for (b, v) in chart.bars.iter_mut().zip([900.0, 40.0, 1.5]) {
            b.value = v;
        }
        // A long note narrows the plot, as on /compare.
        chart.bars[1].note =
            "40.0 FPS · 25.0 ms (×0.013, 95% CI 0.012–0.014) not distinguishable".to_owned();
        chart.log = true;
        let svg = bar_chart(&chart).into_string();
        let ticks = tick_texts(&svg);
        assert!(ticks.len() >= 4, "{svg}");
        for w in ticks.windows(2) {
            let ((a, la), (b, lb)) = (&w[0], &w[1]);
            let room = (text_width(la) + text_width(lb)) / 2.0;
            assert!(b - a >= room, "labels {la} at {a} and {lb} at {b} overlap");
        }
        for decade in ["1", "10", "100", "1000"] {
            assert!(
                ticks.iter().any(|(_, l)| l == decade),
                "{decade} missing: {ticks:?}"
            );
        }
        // Every tick keeps its grid line.
        assert!(svg.matches("class=\"grid\"").count() > ticks.len());
    }

    #[test]
    fn label_thinning_keeps_preferred_labels_and_drops_crowded_ones() {
        // Three labels 20 px wide, 10 px apart: only every other one fits.
        let labels = [(0.0, 20.0), (10.0, 20.0), (20.0, 20.0), (60.0, 20.0)];
        assert_eq!(
            shown_labels(&labels, |_| false),
            vec![true, false, false, true]
        );
        assert_eq!(
            shown_labels(&labels, |i| i == 1),
            vec![false, true, false, true]
        );
        assert!(is_decade(1000.0) && is_decade(0.01) && !is_decade(2000.0) && !is_decade(0.0));
    }

    #[test]
    fn empty_bar_chart_says_so() {
        let s = bar_chart(&bars(0)).into_string();
        assert!(s.contains("no results"));
        assert!(!s.contains("class=\"bar\""));
    }

    #[test]
    fn xy_chart_draws_log_log_lines_and_drops_non_positive_points() {
        let mut a = Series::new("GPU A", "a", Mark::Line);
        a.points = vec![(0.25, 0.1), (1.0, 0.05), (4.0, 0.025), (8.0, 0.0)];
        let mut g = Series::new("1/√t", "guide", Mark::Guide);
        g.points = vec![(0.25, 0.1), (8.0, 0.1 * (0.25f64 / 8.0).sqrt())];
        let chart = XyChart {
            id: "e".into(),
            title: "error".into(),
            x: Axis::log("run time (s)"),
            y: Axis {
                fmt: fmt_percent,
                ..Axis::log("relative 95% error")
            },
            series: vec![a, g],
            caption: None,
        };
        let s = xy_chart(&chart).into_string();
        // The zero point cannot be drawn on a log axis.
        assert_eq!(s.matches("class=\"pt\"").count(), 3);
        assert_eq!(s.matches("class=\"line\"").count(), 2);
        assert!(s.contains(">10%<"));
        assert!(s.contains("series guide"));
        assert!(!s.contains("NaN"));
        assert!(!s.contains("inf"));
    }

    #[test]
    fn xy_chart_draws_cost_intervals_as_bars_inside_the_plot() {
        let mut a = Series::new("pom", "pom", Mark::Points);
        a.points = vec![(1.0, 0.1), (2.0, 0.05), (3.0, 0.02)];
        // No bar, a bar, and a bar wider than the axis (cut at the plot's edge).
        a.x_err = vec![0.0, 0.25, 50.0];
        let chart = XyChart {
            id: "q".into(),
            title: "quality".into(),
            x: Axis {
                zero: true,
                ..Axis::linear("ms")
            },
            y: Axis::log("rmse"),
            series: vec![a],
            caption: None,
        };
        let s = xy_chart(&chart).into_string();
        assert_eq!(s.matches("<line class=\"err\"").count(), 2, "{s}");
        assert!(!s.contains("NaN"));
        // Every bar stays within the plot's x range.
        for part in s.split("<line class=\"err\"").skip(1) {
            for key in ["x1=\"", "x2=\""] {
                let at = part.find(key).expect("coordinate") + key.len();
                let x: f64 = part[at..]
                    .split('"')
                    .next()
                    .expect("value")
                    .parse()
                    .expect("num");
                assert!((0.0..=2000.0).contains(&x), "{x}");
            }
        }
    }
}
