//! Interleaved rounds: every scene still running gets one stretch of frames per round, in an
//! order that changes from round to round, until each has reached its target or its time cap.
//!
//! Why rounds: a scene measured in one block meets the machine as it is during that block,
//! and a rerun meets it as it is minutes later. Spreading each scene over the whole run makes
//! its mean the run's mean and lets the spread between rounds show the drift (see
//! [`super::estimate`]); varying the order keeps any scene from always following the same one
//! (caches, clocks ramping after a light scene).

use glperf_shared::{Bound, ErrorPoint, LoadInfo};

use super::estimate::{estimate, Estimate, RoundTotal};
use super::load::{LoadProbe, LoadTotals};
use super::verdict::{decide, stretch_bound, timer_fails, StretchClocks, Verdict};
use super::{
    Clock, FrameSource, FrameTimer, Normalized, ProgressSink, RunProgress, SceneProgressLine,
};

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
    /// Wall-clock frame times in frame order, ms: one method for the whole result (pipelined
    /// with the timer, or finished one by one; see [`super::verdict`]). Their sum is the wall
    /// time: the mean and the interval come from them.
    pub samples_ms: Vec<f64>,
    /// The frames' own times in frame order, ms, for the percentiles (median, p99, 1 % low):
    /// the same as `samples_ms` where frames were finished one by one or the CPU was the
    /// limit; on a GPU-bound pipelined stretch the timer's per-frame results scaled to the
    /// stretch's wall time (see [`frame_times`]). Same count and sum as `samples_ms`.
    pub frame_times_ms: Vec<f64>,
    /// Per round: frames, Σ wall-clock ms, time.
    pub rounds: Vec<RoundTotal>,
    pub estimate: Option<Estimate>,
    pub verdict: Verdict,
    pub frames: u64,
    /// Σ wall time of the scene's stretches (after a restart, of the stretches since).
    pub wall_s: f64,
    /// Σ GPU timer results of the stretches; `None` when the timer was never tried or was
    /// dropped (the stretches it timed were thrown away).
    pub gpu_s: Option<f64>,
    /// Σ CPU time inside the draw calls.
    pub submit_s: f64,
    /// Σ time inside the source's and timer's calls (the rest is the loop's bookkeeping).
    pub inside_gl_s: f64,
    pub error_vs_time: Vec<ErrorPoint>,
    pub reached_target: bool,
    pub last_frame: u64,
    pub load: Option<LoadInfo>,
    /// Measured seconds thrown away when the timer was dropped (0 when it was not).
    pub discarded_s: f64,
}

#[derive(Debug, Clone, Copy)]
struct Stretch {
    wall_at: usize,
    wall_len: usize,
    /// The stretch's per-frame timer results in `Track::timer_ms` (none for a finished one).
    timer_at: usize,
    timer_len: usize,
    clocks: StretchClocks,
    t_mid_s: f64,
}

/// What one stretch's frame loop measured.
struct Loop {
    frames: u64,
    /// Σ timer results and how many there were (0 without a timer).
    gpu_s: f64,
    gpu_results: u64,
    submit_s: f64,
    /// The first frame's submission (pipelined frames only).
    fill_s: f64,
    inside_s: f64,
    t_start: f64,
    t_end: f64,
}

struct Track {
    wall_ms: Vec<f64>,
    /// Per-frame timer results of the pipelined stretches, ms, in frame order.
    timer_ms: Vec<f64>,
    stretches: Vec<Stretch>,
    timer_on: bool,
    timer_tried: bool,
    dropped: Option<String>,
    discarded_s: f64,
    inside_s: f64,
    next_frame: u64,
    fps_est: f64,
    done: bool,
    reached: bool,
    rel: f64,
    /// Rounds at which a scene that met its target stops (see [`check_stop`]).
    confirm_until: Option<usize>,
    /// The widest own interval since the target was met (relative).
    widest_since_target: f64,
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
            timer_ms: Vec::new(),
            stretches: Vec::new(),
            timer_on: slot.timer.is_some(),
            timer_tried: slot.timer.is_some(),
            dropped: None,
            discarded_s: 0.0,
            inside_s: 0.0,
            next_frame: slot.first_frame,
            fps_est: fps,
            done: false,
            reached: false,
            rel: f64::INFINITY,
            confirm_until: None,
            widest_since_target: 0.0,
            load: LoadTotals::default(),
        }
    }

    fn measured_s(&self) -> f64 {
        self.stretches.iter().map(|s| s.clocks.wall_s).sum()
    }

    fn frames(&self) -> u64 {
        self.wall_ms.len() as u64
    }

    fn clocks(&self) -> Vec<StretchClocks> {
        self.stretches.iter().map(|s| s.clocks).collect()
    }

    fn verdict(&self, rel: f64) -> Verdict {
        decide(
            &self.clocks(),
            self.timer_tried,
            self.dropped.as_deref(),
            rel,
        )
    }

    /// Wall-clock totals of each round.
    fn rounds(&self) -> Vec<RoundTotal> {
        self.stretches
            .iter()
            .map(|s| RoundTotal {
                frames: s.wall_len as u64,
                total_ms: self.wall_ms[s.wall_at..s.wall_at + s.wall_len].iter().sum(),
                t_mid_s: s.t_mid_s,
            })
            .collect()
    }

    fn estimate(&self) -> Option<Estimate> {
        estimate(&self.rounds(), &self.wall_ms)
    }

    /// Gives up the timer: everything measured so far was pipelined and is thrown away, and
    /// the scene starts again, finished frame by frame, with its full time budget (a drop
    /// comes after [`super::verdict::MIN_CHECK_S`] in most cases, so this costs little).
    fn drop_timer(&mut self, why: String) {
        self.timer_on = false;
        self.dropped = Some(why);
        self.discarded_s += self.measured_s();
        self.wall_ms.clear();
        self.timer_ms.clear();
        self.stretches.clear();
        self.inside_s = 0.0;
        self.load = LoadTotals::default();
        self.rel = f64::INFINITY;
        self.confirm_until = None;
        self.widest_since_target = 0.0;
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
    let wall_at = track.wall_ms.len();
    let timer_at = track.timer_ms.len();
    let cpu_before = load.cpu_times();

    slot.source.bind();
    let timer = if track.timer_on {
        slot.timer.as_deref_mut()
    } else {
        None
    };
    let pipelined = timer.is_some();
    let l = match timer {
        Some(t) => frames_with_timer(slot.source, t, track, clock, stretch_s, cap),
        None => frames_with_finish(slot.source, track, clock, stretch_s, cap),
    };
    let cpu_after = load.cpu_times();
    track.load.add_stretch(cpu_before, cpu_after);

    let wall_s = l.t_end - l.t_start;
    track.stretches.push(Stretch {
        wall_at,
        wall_len: track.wall_ms.len() - wall_at,
        timer_at,
        timer_len: track.timer_ms.len() - timer_at,
        clocks: StretchClocks {
            wall_s,
            // A timer that loses results cannot be checked frame by frame.
            gpu_s: (pipelined && l.gpu_results == l.frames).then_some(l.gpu_s),
            submit_s: l.submit_s,
            fill_s: l.fill_s,
            pipelined,
        },
        t_mid_s: 0.5 * (l.t_start + l.t_end) - run_start_s,
    });
    track.inside_s += l.inside_s;
    track.next_frame += l.frames;
    if wall_s > 0.0 {
        track.fps_est = (l.frames as f64 / wall_s).max(0.1);
    }
    if pipelined {
        if let Some(why) = timer_fails(&track.clocks()) {
            track.drop_timer(why);
        }
    }
}

/// Frames with the GPU timer: not finished one by one, so CPU and GPU overlap as in an
/// application. The wall-clock frame time is the interval between frame starts; the last one
/// ends when the stretch's closing finish returns, so the samples add up to the wall time.
fn frames_with_timer(
    source: &mut dyn FrameSource,
    timer: &mut dyn FrameTimer,
    track: &mut Track,
    clock: &dyn Clock,
    stretch_s: f64,
    cap: usize,
) -> Loop {
    let t_start = clock.now_s();
    let mut t_prev = t_start;
    let (mut frames, mut submit_s, mut inside_s) = (0u64, 0.0, 0.0);
    let (mut gpu_ms, mut gpu_results, mut fill_s) = (0.0, 0u64, 0.0);
    let mut frame = track.next_frame;
    loop {
        // The first frame starts at the stretch's start, so that the samples add up to its
        // wall time exactly.
        let t0 = if frames == 0 { t_start } else { clock.now_s() };
        if frames > 0 {
            track.wall_ms.push((t0 - t_prev) * 1e3);
        }
        t_prev = t0;
        if let Some(ms) = timer.begin() {
            gpu_ms += ms;
            gpu_results += 1;
            track.timer_ms.push(ms);
        }
        let a = clock.now_s();
        source.draw(frame);
        let b = clock.now_s();
        timer.end();
        if frames == 0 {
            fill_s = b - a;
        }
        submit_s += b - a;
        frame += 1;
        frames += 1;
        let now = clock.now_s();
        inside_s += now - t0;
        if now - t_start >= stretch_s || frames as usize >= cap {
            break;
        }
    }
    let t0 = clock.now_s();
    source.finish();
    let timer_ms = &mut track.timer_ms;
    timer.drain(&mut |ms| {
        gpu_ms += ms;
        gpu_results += 1;
        timer_ms.push(ms);
    });
    let t_end = clock.now_s();
    inside_s += t_end - t0;
    track.wall_ms.push((t_end - t_prev) * 1e3);
    Loop {
        frames,
        gpu_s: gpu_ms / 1e3,
        gpu_results,
        submit_s,
        fill_s,
        inside_s,
        t_start,
        t_end,
    }
}

/// Frames timed by the CPU clock around draw + `glFinish`.
fn frames_with_finish(
    source: &mut dyn FrameSource,
    track: &mut Track,
    clock: &dyn Clock,
    stretch_s: f64,
    cap: usize,
) -> Loop {
    let t_start = clock.now_s();
    let mut t_prev = t_start;
    let (mut frames, mut submit_s, mut inside_s) = (0u64, 0.0, 0.0);
    let mut frame = track.next_frame;
    let t_end = loop {
        // The first frame starts at the stretch's start, so that the samples add up to its
        // wall time exactly.
        let t0 = if frames == 0 { t_start } else { clock.now_s() };
        if frames > 0 {
            track.wall_ms.push((t0 - t_prev) * 1e3);
        }
        t_prev = t0;
        source.draw(frame);
        let a = clock.now_s();
        source.finish();
        submit_s += a - t0;
        frame += 1;
        frames += 1;
        let now = clock.now_s();
        inside_s += now - t0;
        if now - t_start >= stretch_s || frames as usize >= cap {
            break now;
        }
    };
    track.wall_ms.push((t_end - t_prev) * 1e3);
    Loop {
        frames,
        gpu_s: 0.0,
        gpu_results: 0,
        submit_s,
        fill_s: 0.0,
        inside_s,
        t_start,
        t_end,
    }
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
            check_stop(t, opts);
        }
        progress.update(&run_progress(round, slots, &tracks, opts));
    }
    slots
        .iter()
        .zip(tracks)
        .map(|(s, t)| finish_track(s, &t))
        .collect()
}

/// A scene that met its target runs this many times the rounds it had then before it stops.
pub const CONFIRM_FACTOR: usize = 2;

/// The stopping rule after a round. Once the run's own interval is within the target (after
/// `min_rounds` and `min_time_s`), the scene is not stopped there: the moment was chosen
/// *because* the interval looked narrow, and on a machine whose speed wanders that is where a
/// slow wave is flat — at its crest, far from its mean. So it runs [`CONFIRM_FACTOR`] times the
/// rounds it had then, whatever its interval does, and reports the widest own interval it had
/// from that moment on (so the lucky moment alone never sets the reported error). Otherwise,
/// or if the time cap comes first, it stops at the cap.
fn check_stop(t: &mut Track, opts: &Normalized) {
    t.rel = t.estimate().map_or(f64::INFINITY, |e| e.rel);
    let rounds = t.stretches.len();
    match t.confirm_until {
        Some(until) => {
            t.widest_since_target = t.widest_since_target.max(t.rel);
            if rounds >= until {
                t.done = true;
                t.reached = true;
            }
        }
        None => {
            let enough = rounds >= opts.min_rounds && t.measured_s() >= opts.min_time_s;
            if enough && t.rel <= opts.target_rel_error {
                t.confirm_until = Some(rounds * CONFIRM_FACTOR);
                t.widest_since_target = t.rel;
            }
        }
    }
    if t.measured_s() >= opts.max_time_s * (1.0 - 1e-9) {
        t.done = true;
    }
}

fn run_progress(
    round: usize,
    slots: &[Slot<'_>],
    tracks: &[Track],
    opts: &Normalized,
) -> RunProgress {
    RunProgress {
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
            .zip(tracks)
            .map(|(s, t)| SceneProgressLine {
                scene: s.scene,
                measured_s: t.measured_s(),
                frames: t.frames(),
                rel_ci95: t.rel,
                done: t.done,
            })
            .collect(),
    }
}

fn finish_track(slot: &Slot<'_>, t: &Track) -> SceneTiming {
    let rounds = t.rounds();
    let frame_times = frame_times(&t.wall_ms, &t.timer_ms, &t.stretches);
    let est = estimate(&rounds, &t.wall_ms).map(|e| {
        e.at_least(t.widest_since_target, &t.wall_ms)
            .for_frames(&frame_times)
    });
    let verdict = t.verdict(est.map_or(f64::INFINITY, |e| e.rel));
    let mut error_vs_time = error_curve(&rounds, &t.wall_ms, &t.stretches);
    // The curve ends at the reported estimate.
    if let (Some(last), Some(e)) = (error_vs_time.last_mut(), est) {
        last.rel_ci95 = e.rel;
    }
    let clocks = t.clocks();
    SceneTiming {
        scene: slot.scene,
        samples_ms: t.wall_ms.clone(),
        frame_times_ms: frame_times,
        estimate: est,
        verdict,
        frames: t.frames(),
        wall_s: t.measured_s(),
        gpu_s: (t.timer_tried && t.dropped.is_none())
            .then(|| clocks.iter().filter_map(|c| c.gpu_s).sum()),
        submit_s: clocks.iter().map(|c| c.submit_s).sum(),
        inside_gl_s: t.inside_s,
        error_vs_time,
        reached_target: t.reached,
        last_frame: t.next_frame.saturating_sub(1),
        load: t.load.info(),
        discarded_s: t.discarded_s,
        rounds,
    }
}

/// The frames' own times, for the percentiles. A pipelined frame's wall-clock sample is the gap
/// between two frame starts, and on a GPU-bound stretch that gap is how long the CPU waited,
/// not how long the frame took: a driver whose timer read waits for all the work queued (one
/// fence per batch) gives one long gap and several gaps of a bare submission, so the median
/// of the gaps is a submission time (seen: median 0.008 ms at 2,355 FPS). There the timer's
/// per-frame results are the frame times; they are scaled so that they add up to the
/// stretch's wall time, as the gaps do, which keeps the mean the wall clock's. Elsewhere — frames
/// finished one by one, CPU-bound stretches (the gaps are the CPU's frame times), a stretch
/// without a result for every frame — the wall-clock samples are the frame times.
fn frame_times(wall_ms: &[f64], timer_ms: &[f64], stretches: &[Stretch]) -> Vec<f64> {
    let mut out = Vec::with_capacity(wall_ms.len());
    for s in stretches {
        let wall = &wall_ms[s.wall_at..s.wall_at + s.wall_len];
        let timer = &timer_ms[s.timer_at..s.timer_at + s.timer_len];
        let wall_total: f64 = wall.iter().sum();
        let timer_total: f64 = timer.iter().sum();
        let from_timer = s.clocks.pipelined
            && timer.len() == wall.len()
            && timer_total > 0.0
            && stretch_bound(&s.clocks) == Bound::Gpu;
        if from_timer {
            let k = wall_total / timer_total;
            out.extend(timer.iter().map(|ms| ms * k));
        } else {
            out.extend_from_slice(wall);
        }
    }
    out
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
        t_s += s.clocks.wall_s;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn stretch(
        wall_at: usize,
        len: usize,
        timer_at: usize,
        timer_len: usize,
        c: StretchClocks,
    ) -> Stretch {
        Stretch {
            wall_at,
            wall_len: len,
            timer_at,
            timer_len,
            clocks: c,
            t_mid_s: 0.0,
        }
    }

    fn piped(wall_s: f64, gpu_s: f64, submit_s: f64) -> StretchClocks {
        StretchClocks {
            wall_s,
            gpu_s: Some(gpu_s),
            submit_s,
            fill_s: 0.0,
            pipelined: true,
        }
    }

    #[test]
    fn frame_times_come_from_the_timer_only_on_gpu_bound_pipelined_stretches() {
        // Stretch 1: GPU-bound, pipelined, gaps of one wait and two submissions; the timer says
        // 2, 2, 2 ms and the wall time is 6.6 ms, so each frame is 2.2 ms.
        // Stretch 2: CPU-bound pipelined (submission 1 ms of 1.1 ms per frame): the gaps.
        // Stretch 3: finished frames: the gaps.
        // Stretch 4: GPU-bound but a result missing: the gaps.
        let wall = [
            6.0, 0.3, 0.3, //
            1.1, 1.2, 1.0, //
            3.0, 4.0, //
            5.0, 1.0,
        ];
        let timer = [2.0, 2.0, 2.0, 0.5, 0.5, 0.5, 3.0];
        let finished = StretchClocks {
            wall_s: 0.007,
            gpu_s: None,
            submit_s: 0.001,
            fill_s: 0.0,
            pipelined: false,
        };
        let stretches = [
            stretch(0, 3, 0, 3, piped(0.0066, 0.006, 0.0003)),
            stretch(3, 3, 3, 3, piped(0.0033, 0.0015, 0.003)),
            stretch(6, 2, 6, 0, finished),
            stretch(8, 2, 6, 1, piped(0.006, 0.003, 0.0002)),
        ];
        let f = frame_times(&wall, &timer, &stretches);
        assert_eq!(f.len(), wall.len());
        for (got, want) in f[..3].iter().zip([2.2, 2.2, 2.2]) {
            assert!((got - want).abs() < 1e-12, "{f:?}");
        }
        assert_eq!(&f[3..], &wall[3..]);
        assert!((f.iter().sum::<f64>() - wall.iter().sum::<f64>()).abs() < 1e-9);
        // A timer that read zero leaves the gaps.
        let zero = [0.0, 0.0, 0.0];
        assert_eq!(
            frame_times(&wall[..3], &zero, &stretches[..1]),
            wall[..3].to_vec()
        );
    }
}
