//! Interleaved rounds: every scene still running gets one stretch of frames per round, in an
//! order that changes from round to round, until each has reached its target or its time cap.
//!
//! Why rounds: a scene measured in one block meets the machine as it is during that block,
//! and a rerun meets it as it is minutes later. Spreading each scene over the whole run makes
//! its mean the run's mean and lets the spread between rounds show the drift (see
//! [`super::estimate`]); varying the order keeps any scene from always following the same one
//! (caches, clocks ramping after a light scene).

use glperf_shared::{ErrorPoint, LoadInfo};

use super::estimate::{estimate, Estimate, RoundTotal};
use super::load::{LoadProbe, LoadTotals};
use super::verdict::{decide, ClockSums, Verdict};
use super::{
    Clock, FrameSource, FrameTimer, Normalized, ProgressSink, RunProgress, SceneProgressLine,
};
use glperf_shared::TimingSource;

/// Most `error_vs_time` points per scene (the validator's limit).
pub const MAX_ERROR_POINTS: usize = glperf_shared::validate::MAX_ERROR_POINTS;

/// Most frames one stretch may hold (its buffers are reserved before it starts).
const MAX_STRETCH_FRAMES: usize = 1 << 22;

/// One scene as the rounds see it.
pub struct Slot<'s> {
    pub scene: u8,
    pub source: &'s mut dyn FrameSource,
    /// The GPU timer, when the warm-up found it worth trying.
    pub timer: Option<&'s mut dyn FrameTimer>,
    /// First frame index of the timed part (the warm-up drew the ones before).
    pub first_frame: u64,
    /// Frame rate seen in the warm-up, to size the first stretch's buffers.
    pub expected_fps: f64,
}

/// One scene's timed part.
#[derive(Debug, Clone)]
pub struct SceneTiming {
    pub scene: u8,
    /// Headline frame times in frame order, ms (GPU timer or wall clock, see `verdict`).
    pub samples_ms: Vec<f64>,
    /// Per round: frames, Σ headline ms, time.
    pub rounds: Vec<RoundTotal>,
    pub estimate: Option<Estimate>,
    pub verdict: Verdict,
    pub frames: u64,
    /// Σ wall time of the scene's stretches.
    pub wall_s: f64,
    /// Σ GPU timer results of the stretches timed with it; `None` when it was never tried.
    pub gpu_s: Option<f64>,
    /// Σ CPU time inside the draw calls.
    pub submit_s: f64,
    /// Σ time inside the source's and timer's calls (the rest is the loop's bookkeeping).
    pub inside_gl_s: f64,
    pub error_vs_time: Vec<ErrorPoint>,
    pub reached_target: bool,
    pub last_frame: u64,
    pub load: Option<LoadInfo>,
}

#[derive(Debug, Clone, Copy)]
struct Stretch {
    wall_at: usize,
    wall_len: usize,
    gpu_at: usize,
    gpu_len: usize,
    wall_s: f64,
    gpu_s: f64,
    t_mid_s: f64,
}

struct Track {
    wall_ms: Vec<f64>,
    gpu_ms: Vec<f64>,
    stretches: Vec<Stretch>,
    timer_on: bool,
    timer_tried: bool,
    dropped: Option<String>,
    timed: ClockSums,
    all: ClockSums,
    inside_s: f64,
    next_frame: u64,
    fps_est: f64,
    done: bool,
    reached: bool,
    rel: f64,
    load: LoadTotals,
}

impl Track {
    fn new(slot: &Slot<'_>) -> Self {
        let fps = if slot.expected_fps.is_finite() && slot.expected_fps > 0.0 {
            slot.expected_fps
        } else {
            1000.0
        };
        Self {
            wall_ms: Vec::new(),
            gpu_ms: Vec::new(),
            stretches: Vec::new(),
            timer_on: slot.timer.is_some(),
            timer_tried: slot.timer.is_some(),
            dropped: None,
            timed: ClockSums::default(),
            all: ClockSums::default(),
            inside_s: 0.0,
            next_frame: slot.first_frame,
            fps_est: fps,
            done: false,
            reached: false,
            rel: f64::INFINITY,
            load: LoadTotals::default(),
        }
    }

    fn measured_s(&self) -> f64 {
        self.all.wall_s
    }

    fn frames(&self) -> u64 {
        self.wall_ms.len() as u64
    }

    fn verdict(&self) -> Verdict {
        decide(
            &self.timed,
            &self.all,
            self.timer_tried,
            self.dropped.as_deref(),
        )
    }

    /// Round totals and samples of the headline clock of `v`.
    fn headline(&self, v: &Verdict) -> (Vec<RoundTotal>, &[f64]) {
        let gpu = v.timing_source == TimingSource::GpuTimer;
        let samples: &[f64] = if gpu { &self.gpu_ms } else { &self.wall_ms };
        let rounds = self
            .stretches
            .iter()
            .map(|s| {
                let (at, len) = if gpu {
                    (s.gpu_at, s.gpu_len)
                } else {
                    (s.wall_at, s.wall_len)
                };
                RoundTotal {
                    frames: len as u64,
                    total_ms: samples[at..at + len].iter().sum(),
                    t_mid_s: s.t_mid_s,
                }
            })
            .collect();
        (rounds, samples)
    }

    fn estimate(&self) -> Option<Estimate> {
        let v = self.verdict();
        let (rounds, samples) = self.headline(&v);
        estimate(&rounds, samples)
    }
}

/// Runs one stretch of `slot`: frames until `stretch_s` has passed (at least one), then a
/// finish so that the stretch's wall time holds all of its GPU work.
fn run_stretch(
    slot: &mut Slot<'_>,
    track: &mut Track,
    clock: &dyn Clock,
    load: &mut dyn LoadProbe,
    stretch_s: f64,
    run_start_s: f64,
) {
    let cap = ((stretch_s * track.fps_est * 4.0).ceil() as usize + 16).min(MAX_STRETCH_FRAMES);
    track.wall_ms.reserve(cap + 1);
    track.gpu_ms.reserve(cap + 16);
    let wall_at = track.wall_ms.len();
    let gpu_at = track.gpu_ms.len();
    let cpu_before = load.cpu_times();

    slot.source.bind();
    let timer = if track.timer_on {
        slot.timer.as_deref_mut()
    } else {
        None
    };
    let (frames, submit_s, inside_s, t_start, t_end) = match timer {
        Some(t) => frames_with_timer(slot.source, t, track, clock, stretch_s, cap),
        None => frames_with_finish(slot.source, track, clock, stretch_s, cap),
    };
    let cpu_after = load.cpu_times();
    track.load.add_stretch(cpu_before, cpu_after);

    let wall_s = t_end - t_start;
    let gpu_len = track.gpu_ms.len() - gpu_at;
    let gpu_s = track.gpu_ms[gpu_at..].iter().sum::<f64>() / 1e3;
    let timed = gpu_len > 0 || track.timer_on;
    track.stretches.push(Stretch {
        wall_at,
        wall_len: track.wall_ms.len() - wall_at,
        gpu_at,
        gpu_len,
        wall_s,
        gpu_s,
        t_mid_s: 0.5 * (t_start + t_end) - run_start_s,
    });
    track.all.add(wall_s, 0.0, submit_s);
    track.inside_s += inside_s;
    if timed {
        if gpu_len != frames as usize {
            // A timer that loses results cannot be checked frame by frame: count it as failed.
            track.timed.add(wall_s, 0.0, submit_s);
        } else {
            track.timed.add(wall_s, gpu_s, submit_s);
        }
        if track.timed.timer_fails() {
            track.timer_on = false;
            track.dropped = Some(track.timed.disagreement());
        }
    }
    track.next_frame += frames;
    if wall_s > 0.0 {
        track.fps_est = (frames as f64 / wall_s).max(0.1);
    }
}

/// Frames with the GPU timer: not finished one by one, so CPU and GPU overlap as in an
/// application. The wall-clock frame time is the interval between frame starts.
fn frames_with_timer(
    source: &mut dyn FrameSource,
    timer: &mut dyn FrameTimer,
    track: &mut Track,
    clock: &dyn Clock,
    stretch_s: f64,
    cap: usize,
) -> (u64, f64, f64, f64, f64) {
    let t_start = clock.now_s();
    let mut t_prev = t_start;
    let (mut frames, mut submit, mut inside) = (0u64, 0.0, 0.0);
    let mut frame = track.next_frame;
    loop {
        let t0 = clock.now_s();
        if frames > 0 {
            track.wall_ms.push((t0 - t_prev) * 1e3);
        }
        t_prev = t0;
        if let Some(ms) = timer.begin() {
            track.gpu_ms.push(ms);
        }
        let a = clock.now_s();
        source.draw(frame);
        let b = clock.now_s();
        timer.end();
        submit += b - a;
        frame += 1;
        frames += 1;
        let now = clock.now_s();
        inside += now - t0;
        if now - t_start >= stretch_s || frames as usize >= cap {
            break;
        }
    }
    let t0 = clock.now_s();
    source.finish();
    timer.drain(&mut |ms| track.gpu_ms.push(ms));
    let t_end = clock.now_s();
    inside += t_end - t0;
    track.wall_ms.push((t_end - t_prev) * 1e3);
    (frames, submit, inside, t_start, t_end)
}

/// Frames timed by the CPU clock around draw + `glFinish`.
fn frames_with_finish(
    source: &mut dyn FrameSource,
    track: &mut Track,
    clock: &dyn Clock,
    stretch_s: f64,
    cap: usize,
) -> (u64, f64, f64, f64, f64) {
    let t_start = clock.now_s();
    let mut t_prev = t_start;
    let (mut frames, mut submit, mut inside) = (0u64, 0.0, 0.0);
    let mut frame = track.next_frame;
    let t_end = loop {
        let t0 = clock.now_s();
        if frames > 0 {
            track.wall_ms.push((t0 - t_prev) * 1e3);
        }
        t_prev = t0;
        source.draw(frame);
        let a = clock.now_s();
        source.finish();
        submit += a - t0;
        frame += 1;
        frames += 1;
        let now = clock.now_s();
        inside += now - t0;
        if now - t_start >= stretch_s || frames as usize >= cap {
            break now;
        }
    };
    track.wall_ms.push((t_end - t_prev) * 1e3);
    (frames, submit, inside, t_start, t_end)
}

/// The order of round `round`: a fixed shuffle per round (deterministic, so two runs of the
/// same scenes alternate them the same way).
fn round_order(active: &mut [usize], round: usize) {
    let mut x = (round as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    for i in (1..active.len()).rev() {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let j = (x % (i as u64 + 1)) as usize;
        active.swap(i, j);
    }
}

/// Measures every slot in interleaved rounds (see the module documentation).
pub fn measure_rounds(
    slots: &mut [Slot<'_>],
    clock: &dyn Clock,
    load: &mut dyn LoadProbe,
    opts: &Normalized,
    progress: &dyn ProgressSink,
) -> Vec<SceneTiming> {
    let stretch_s = opts.stretch_s();
    let mut tracks: Vec<Track> = slots.iter().map(Track::new).collect();
    let run_start = clock.now_s();
    let mut round = 0usize;
    loop {
        let mut active: Vec<usize> = (0..tracks.len()).filter(|&i| !tracks[i].done).collect();
        if active.is_empty() {
            break;
        }
        round_order(&mut active, round);
        for &i in &active {
            let remaining = (opts.max_time_s - tracks[i].measured_s()).max(0.0);
            let this = stretch_s.min(remaining);
            run_stretch(&mut slots[i], &mut tracks[i], clock, load, this, run_start);
        }
        let (loadavg, mhz) = load.loadavg_and_mhz();
        round += 1;
        for &i in &active {
            let t = &mut tracks[i];
            t.load.add_round(loadavg, mhz);
            t.rel = t.estimate().map_or(f64::INFINITY, |e| e.rel);
            let enough = t.stretches.len() >= opts.min_rounds && t.measured_s() >= opts.min_time_s;
            if enough && t.rel <= opts.target_rel_error {
                t.done = true;
                t.reached = true;
            } else if t.measured_s() >= opts.max_time_s * (1.0 - 1e-9) {
                t.done = true;
            }
        }
        progress.update(&RunProgress {
            round,
            measured_s: tracks.iter().map(Track::measured_s).sum(),
            budget_s: tracks
                .iter()
                .map(|t| {
                    if t.done {
                        t.measured_s()
                    } else {
                        opts.max_time_s
                    }
                })
                .sum(),
            scenes: slots
                .iter()
                .zip(&tracks)
                .map(|(s, t)| SceneProgressLine {
                    scene: s.scene,
                    measured_s: t.measured_s(),
                    frames: t.frames(),
                    rel_ci95: t.rel,
                    done: t.done,
                })
                .collect(),
        });
    }
    slots
        .iter()
        .zip(tracks)
        .map(|(s, t)| finish_track(s, &t))
        .collect()
}

fn finish_track(slot: &Slot<'_>, t: &Track) -> SceneTiming {
    let verdict = t.verdict();
    let (rounds, samples) = t.headline(&verdict);
    let est = estimate(&rounds, samples);
    let error_vs_time = error_curve(&rounds, samples, &t.stretches);
    SceneTiming {
        scene: slot.scene,
        samples_ms: samples.to_vec(),
        estimate: est,
        verdict,
        frames: t.frames(),
        wall_s: t.all.wall_s,
        gpu_s: t
            .timer_tried
            .then(|| t.stretches.iter().map(|s| s.gpu_s).sum()),
        submit_s: t.all.submit_s,
        inside_gl_s: t.inside_s,
        error_vs_time,
        reached_target: t.reached,
        last_frame: t.next_frame.saturating_sub(1),
        load: t.load.info(),
        rounds,
    }
}

/// The error a user would have got by stopping after each round: the same estimator on the
/// first k rounds, at the measured time of those rounds. At most [`MAX_ERROR_POINTS`] points,
/// spread evenly over the rounds, always ending with the reported estimate.
fn error_curve(rounds: &[RoundTotal], samples: &[f64], stretches: &[Stretch]) -> Vec<ErrorPoint> {
    let r = rounds.len();
    if r < 2 {
        return Vec::new();
    }
    let candidates: Vec<usize> = (2..=r).collect();
    let keep = if candidates.len() <= MAX_ERROR_POINTS {
        candidates
    } else {
        let n = MAX_ERROR_POINTS;
        let mut v: Vec<usize> = (0..n).map(|i| 2 + (i * (r - 2)) / (n - 1)).collect();
        v.dedup();
        v
    };
    let mut out = Vec::with_capacity(keep.len());
    let (mut t_s, mut frames, mut upto) = (0.0, 0u64, 0usize);
    let mut next = 0usize;
    for (k, (round, s)) in rounds.iter().zip(stretches).enumerate() {
        t_s += s.wall_s;
        frames += round.frames;
        upto += round.frames as usize;
        if keep.get(next) != Some(&(k + 1)) {
            continue;
        }
        next += 1;
        if let Some(e) = estimate(&rounds[..=k], &samples[..upto]) {
            out.push(ErrorPoint {
                t_s,
                frames,
                mean_ms: e.mean,
                rel_ci95: e.rel,
            });
        }
    }
    out
}
