//! The interleaved-rounds measurement on a simulated GPU in simulated time: drift, steps,
//! correlated noise, wrong timers and CPU-bound scenes, over hundreds of seeds with a known
//! true answer.

use glperf_agent::measure::load::NoLoad;
use glperf_agent::measure::rounds::CONFIRM_FACTOR;
use glperf_agent::measure::sim::{SimGpu, SimScene, SimTimer};
use glperf_agent::measure::stats::batch_means_ci;
use glperf_agent::measure::{
    measure_rounds, Clock, FrameSource, MeasureOptions, NoProgress, SceneTiming, Slot,
};
use glperf_shared::{Bound, TimingSource};
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

/// Base GPU cost of the three simulated scenes, ms.
const BASE_MS: [f64; 3] = [2.0, 3.0, 5.0];
/// Per-scene time cap of the simulated runs, seconds.
const MAX_TIME_S: f64 = 3.0;
/// Length of the whole simulated run: every scene runs to its cap.
const RUN_S: f64 = MAX_TIME_S * BASE_MS.len() as f64;

fn opts() -> MeasureOptions {
    MeasureOptions {
        target_rel_error: 1e-9, // never reached: every scene runs to the cap
        min_time_s: 0.5,
        max_time_s: MAX_TIME_S,
        min_rounds: 5,
        planned_rounds: 30,
        ..MeasureOptions::default()
    }
}

/// Machine speed over the run: a factor on every frame's cost at run time `t`.
#[derive(Debug, Clone, Copy)]
enum Drift {
    None,
    /// +10% from the start of the run to its end.
    Linear,
    /// +10% from the middle of the run on.
    Step,
    /// A machine whose speed wanders on every time scale, as a shared VM's does: eight
    /// sinusoids one octave apart (periods 0.5 s to 64 s) with random phases and equal
    /// amplitude, so every octave holds the same variance (flicker noise), 3% in all. Its
    /// expected factor is 1: the true mean frame time is the base cost.
    Wander(u64),
}

/// Random phase of octave `k` of [`Drift::Wander`] with seed `seed` (splitmix64).
fn phase(seed: u64, k: u64) -> f64 {
    let mut z =
        seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (k + 1).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64 * std::f64::consts::TAU
}

impl Drift {
    fn at(self, t: f64) -> f64 {
        match self {
            Drift::None => 1.0,
            Drift::Linear => 1.0 + 0.10 * (t / RUN_S).clamp(0.0, 1.0),
            Drift::Step => {
                if t < RUN_S / 2.0 {
                    1.0
                } else {
                    1.1
                }
            }
            Drift::Wander(seed) => {
                // Amplitude a per octave: total SD a·√(8/2) = 3%.
                let a = 0.03 / 2.0;
                1.0 + (0..8u64)
                    .map(|k| {
                        let period = 0.5 * f64::from(1u32 << k);
                        a * (std::f64::consts::TAU * t / period + phase(seed, k)).sin()
                    })
                    .sum::<f64>()
            }
        }
    }

    /// The long-run mean frame time over the run as a factor of the base cost: frames per
    /// second averaged over the run, inverted (what a user gets from frames / seconds).
    fn long_run_factor(self) -> f64 {
        if let Drift::Wander(_) = self {
            return 1.0;
        }
        let n = 100_000;
        let rate: f64 = (0..n)
            .map(|i| 1.0 / self.at((i as f64 + 0.5) / n as f64 * RUN_S))
            .sum::<f64>()
            / n as f64;
        1.0 / rate
    }
}

/// GPU cost of a frame: base × drift × (1 + AR(1) noise), φ = 0.9, 4% marginal spread.
fn gpu_cost(base: f64, drift: Drift, seed: u64) -> Box<dyn FnMut(f64, u64) -> f64> {
    let mut rng = StdRng::seed_from_u64(seed);
    let phi: f64 = 0.9;
    let sd = 0.04 * (1.0 - phi * phi).sqrt();
    let normal = Normal::new(0.0, sd).expect("valid");
    let mut e = 0.0f64;
    Box::new(move |t, _| {
        e = phi * e + normal.sample(&mut rng);
        base * drift.at(t) * (1.0 + e)
    })
}

fn scenes(gpu: &SimGpu, drift: Drift, seed: u64) -> Vec<SimScene> {
    BASE_MS
        .iter()
        .enumerate()
        .map(|(k, &b)| {
            SimScene::new(
                gpu,
                Box::new(|_, _| 0.02),
                gpu_cost(b, drift, seed * 16 + k as u64),
            )
        })
        .collect()
}

fn interleaved(
    gpu: &SimGpu,
    scenes: &mut [SimScene],
    timers: &mut [Option<SimTimer>],
    o: &MeasureOptions,
) -> Vec<SceneTiming> {
    let mut slots: Vec<Slot<'_>> = scenes
        .iter_mut()
        .zip(timers.iter_mut())
        .enumerate()
        .map(|(k, (s, t))| Slot {
            scene: k as u8 + 1,
            source: s as &mut dyn FrameSource,
            timer: t
                .as_mut()
                .map(|t| t as &mut dyn glperf_agent::measure::FrameTimer),
            first_frame: 100,
            expected_fps: 300.0,
        })
        .collect();
    let o = o.clone().normalized();
    measure_rounds(&mut slots, &gpu.clock(), &mut NoLoad, &o, &NoProgress)
}

/// The design before rounds: each scene in one block, one after the other, frames timed around
/// finish, batch means. Returns (mean, half-width) per scene.
fn sequential(gpu: &SimGpu, scenes: &mut [SimScene]) -> Vec<(f64, f64)> {
    let clock = gpu.clock();
    scenes
        .iter_mut()
        .map(|s| {
            let start = clock.now_s();
            let mut xs = Vec::new();
            let mut frame = 100;
            while clock.now_s() - start < MAX_TIME_S {
                let t0 = clock.now_s();
                s.draw(frame);
                s.finish();
                xs.push((clock.now_s() - t0) * 1e3);
                frame += 1;
            }
            let ci = batch_means_ci(&xs).expect("frames");
            (ci.mean, ci.half_width)
        })
        .collect()
}

struct Coverage {
    new: f64,
    old: f64,
    /// The between-round interval alone (the estimator before the long-memory part).
    between: f64,
    /// Median of the new half-width over the old one.
    width_ratio: f64,
}

fn coverage(drift: Drift, seeds: u64) -> Coverage {
    let (mut new_hits, mut old_hits, mut between_hits, mut n) = (0u32, 0u32, 0u32, 0u32);
    let mut ratios = Vec::new();
    for seed in 0..seeds {
        let drift = match drift {
            Drift::Wander(_) => Drift::Wander(seed),
            d => d,
        };
        let truth = drift.long_run_factor();
        let gpu = SimGpu::new();
        let mut s = scenes(&gpu, drift, seed);
        let mut timers: Vec<Option<SimTimer>> = vec![None, None, None];
        let new = interleaved(&gpu, &mut s, &mut timers, &opts());

        let gpu = SimGpu::new();
        let mut s = scenes(&gpu, drift, seed);
        let old = sequential(&gpu, &mut s);

        for (k, (nt, (om, oh))) in new.iter().zip(&old).enumerate() {
            // A finished frame also holds its 0.02 ms of submission.
            let want = BASE_MS[k] * truth + 0.02;
            let e = nt.estimate.expect("an estimate");
            n += 1;
            new_hits += u32::from((e.mean - want).abs() <= e.half_width);
            between_hits += u32::from((e.mean - want).abs() <= e.between_rel * e.mean);
            old_hits += u32::from((om - want).abs() <= *oh);
            ratios.push(e.half_width / oh);
        }
    }
    ratios.sort_by(f64::total_cmp);
    eprintln!(
        "{drift:?}: coverage of the long-run mean over {seeds} seeds x 3 scenes: rounds {:.1}%, one block \
         + batch means {:.1}%, between rounds alone {:.1}%, median width ratio {:.2}",
        f64::from(new_hits) / f64::from(n) * 100.0,
        f64::from(old_hits) / f64::from(n) * 100.0,
        f64::from(between_hits) / f64::from(n) * 100.0,
        ratios[ratios.len() / 2]
    );
    Coverage {
        new: f64::from(new_hits) / f64::from(n),
        old: f64::from(old_hits) / f64::from(n),
        between: f64::from(between_hits) / f64::from(n),
        width_ratio: ratios[ratios.len() / 2],
    }
}

#[test]
fn a_slow_drift_is_covered_by_rounds_and_missed_by_one_block_per_scene() {
    let c = coverage(Drift::Linear, 300);
    assert!(c.old < 0.8, "old design covered {:.1}%", c.old * 100.0);
    assert!(c.new >= 0.9, "rounds covered {:.1}%", c.new * 100.0);
}

#[test]
fn a_step_change_is_covered_by_rounds_and_missed_by_one_block_per_scene() {
    let c = coverage(Drift::Step, 300);
    assert!(c.old < 0.8, "old design covered {:.1}%", c.old * 100.0);
    assert!(c.new >= 0.9, "rounds covered {:.1}%", c.new * 100.0);
}

#[test]
fn a_stationary_source_keeps_its_coverage_and_a_ci_not_much_wider_than_before() {
    let c = coverage(Drift::None, 300);
    assert!(c.new >= 0.9, "rounds covered {:.1}%", c.new * 100.0);
    assert!(c.old >= 0.85, "batch means covered {:.1}%", c.old * 100.0);
    assert!(
        c.width_ratio <= 1.5,
        "median CI width {:.2}× the batch-means one",
        c.width_ratio
    );
}

#[test]
fn a_wandering_machine_is_covered_by_the_long_memory_part() {
    let c = coverage(Drift::Wander(0), 300);
    eprintln!(
        "wander: {:.1}% vs between rounds alone {:.1}%",
        c.new * 100.0,
        c.between * 100.0
    );
    // Periods up to 64 s against a 9 s run: the slowest octaves cannot be seen inside the run
    // at all, so full coverage is out of reach; the part that can be seen must be used.
    assert!(c.new >= 0.8, "rounds covered {:.1}%", c.new * 100.0);
    assert!(
        c.new >= c.between + 0.2,
        "the long-memory part added too little: {:.1}% against {:.1}%",
        c.new * 100.0,
        c.between * 100.0
    );
}

#[test]
fn drift_is_reported_and_marks_the_scene_non_stationary() {
    let gpu = SimGpu::new();
    let mut s = scenes(&gpu, Drift::Linear, 7);
    let mut timers: Vec<Option<SimTimer>> = vec![None, None, None];
    let t = interleaved(&gpu, &mut s, &mut timers, &opts());
    for st in &t {
        let e = st.estimate.expect("estimate");
        assert!(!e.stationary, "scene {}: {e:?}", st.scene);
        // Each scene saw most of the run's +10%.
        assert!(e.drift_rel > 0.06 && e.drift_rel < 0.14, "{e:?}");
    }
    let gpu = SimGpu::new();
    let mut s = scenes(&gpu, Drift::None, 7);
    let t = interleaved(&gpu, &mut s, &mut timers, &opts());
    assert!(t
        .iter()
        .all(|st| st.estimate.expect("e").drift_rel.abs() < 0.05));
}

#[test]
fn rounds_interleave_every_scene_and_frames_continue_across_stretches() {
    let gpu = SimGpu::new();
    let mut s = scenes(&gpu, Drift::None, 1);
    let mut timers: Vec<Option<SimTimer>> = vec![None, None, None];
    let t = interleaved(&gpu, &mut s, &mut timers, &opts());
    for (st, sim) in t.iter().zip(&s) {
        assert!(st.rounds.len() >= 20, "{} rounds", st.rounds.len());
        assert_eq!(sim.binds as usize, st.rounds.len(), "one bind per stretch");
        assert_eq!(sim.drawn.len() as u64, st.frames);
        for (k, f) in sim.drawn.iter().enumerate() {
            assert_eq!(*f, 100 + k as u64);
        }
        // Stretches of all scenes alternate: rounds' times interleave.
        assert!((st.wall_s - MAX_TIME_S).abs() < 0.05, "{}", st.wall_s);
    }
    let mids: Vec<f64> = t.iter().map(|st| st.rounds[1].t_mid_s).collect();
    assert!(mids
        .iter()
        .all(|&m| m < 2.0 * RUN_S / t[0].rounds.len() as f64 + 0.5));
}

#[test]
fn error_vs_time_uses_the_reported_estimator_and_ends_at_it() {
    let gpu = SimGpu::new();
    let mut s = scenes(&gpu, Drift::None, 2);
    let mut timers: Vec<Option<SimTimer>> = vec![None, None, None];
    let t = interleaved(&gpu, &mut s, &mut timers, &opts());
    for st in &t {
        let e = st.estimate.expect("estimate");
        let last = st.error_vs_time.last().expect("points");
        assert_eq!(last.rel_ci95, e.rel);
        assert_eq!(last.frames, st.frames);
        assert!((last.t_s - st.wall_s).abs() < 1e-9);
        for w in st.error_vs_time.windows(2) {
            assert!(w[1].t_s > w[0].t_s && w[1].frames > w[0].frames);
        }
        // The error falls with run time.
        assert!(st.error_vs_time[0].rel_ci95 > last.rel_ci95);
    }
}

#[test]
fn the_target_is_met_only_after_min_rounds_and_min_time_and_then_confirmed() {
    let gpu = SimGpu::new();
    let mut s = vec![SimScene::constant(&gpu, 0.01, 1.0)];
    let o = MeasureOptions {
        target_rel_error: 0.05,
        ..opts()
    };
    let t = interleaved(&gpu, &mut s, &mut [None], &o);
    assert!(t[0].reached_target);
    // Met after min_rounds, then as many rounds again.
    assert_eq!(t[0].rounds.len(), CONFIRM_FACTOR * o.min_rounds);
    assert!(
        t[0].wall_s >= CONFIRM_FACTOR as f64 * o.min_time_s && t[0].wall_s < 1.5,
        "{}",
        t[0].wall_s
    );
}

/// A ±2 % target that a few seconds of simulated frames reach, with room to stop early.
fn reachable_target() -> MeasureOptions {
    MeasureOptions {
        target_rel_error: 0.02,
        min_time_s: 0.5,
        max_time_s: 10.0,
        min_rounds: 8,
        planned_rounds: 50,
        ..MeasureOptions::default()
    }
}

#[test]
fn a_scene_that_met_its_target_reports_the_widest_interval_since() {
    // Stationary AR(1) frames: the interval shrinks during the confirmation, and the scene
    // still reports the one it had when it met the target (or a wider one).
    let o = reachable_target();
    let (mut wider, mut met) = (0, 0);
    for seed in 0..20 {
        let gpu = SimGpu::new();
        let mut s = scenes(&gpu, Drift::None, seed);
        let mut timers: Vec<Option<SimTimer>> = vec![None, None, None];
        for st in interleaved(&gpu, &mut s, &mut timers, &o) {
            if !st.reached_target {
                continue;
            }
            met += 1;
            let e = st.estimate.expect("estimate");
            let r = st.rounds.len() / CONFIRM_FACTOR;
            let curve = |k: usize| {
                let frames: u64 = st.rounds[..k].iter().map(|x| x.frames).sum();
                glperf_agent::measure::estimate::estimate(
                    &st.rounds[..k],
                    &st.samples_ms[..frames as usize],
                )
                .expect("estimate")
            };
            let own_now = curve(st.rounds.len());
            let widest = (r..=st.rounds.len())
                .map(|k| curve(k).rel)
                .fold(0.0, f64::max);
            assert!(curve(r).rel <= o.target_rel_error, "met at round {r}");
            assert!((e.rel - widest).abs() < 1e-12, "{} against {widest}", e.rel);
            assert_eq!(st.error_vs_time.last().expect("curve").rel_ci95, e.rel);
            assert!((e.half_width - e.rel * e.mean).abs() < 1e-12);
            wider += usize::from(e.rel > own_now.rel);
        }
    }
    assert!(
        wider > 30,
        "only {wider} of the {met} of 60 scenes that met the target reported wider than their \
         last interval"
    );
}

fn mean_vs_wall(t: &SceneTiming) -> f64 {
    let mean = t.samples_ms.iter().sum::<f64>() / t.samples_ms.len() as f64;
    mean / (t.wall_s * 1e3 / t.frames as f64)
}

/// One scene of `base` ms on the GPU with AR(1) noise and `cpu` ms to submit.
fn noisy(gpu: &SimGpu, cpu: f64, base: f64, seed: u64) -> SimScene {
    SimScene::new(
        gpu,
        Box::new(move |_, _| cpu),
        gpu_cost(base, Drift::None, seed),
    )
}

#[test]
fn a_sound_gpu_timer_labels_the_result_and_the_frames_stay_pipelined() {
    let gpu = SimGpu::new();
    // GPU-bound and overlapped: 1 ms to submit, 2 ms on the GPU. Finished one by one, a frame
    // would take 3 ms.
    let mut s = vec![noisy(&gpu, 1.0, 2.0, 3)];
    let mut timers = vec![Some(gpu.timer(1.0))];
    let t = interleaved(&gpu, &mut s, &mut timers, &opts());
    let e = t[0].estimate.expect("estimate");
    assert_eq!(t[0].verdict.timing_source, TimingSource::GpuTimer);
    assert_eq!(t[0].verdict.bound, Some(Bound::Gpu));
    // Pipelined: one finish per stretch, not per frame, and the frame time is the GPU's.
    assert_eq!(s[0].finishes as usize, t[0].rounds.len());
    assert!((e.mean - 2.0).abs() < 0.05, "{}", e.mean);
    // fps, the mean and the interval describe the same wall-clock frames.
    assert!((mean_vs_wall(&t[0]) - 1.0).abs() < 1e-9);
    assert!((e.mean - t[0].wall_s * 1e3 / t[0].frames as f64).abs() < 1e-9);
}

#[test]
fn a_timer_off_by_more_than_the_runs_interval_does_not_label_the_result() {
    // 3 % low: inside a fixed 5 % allowance, outside this run's interval.
    let gpu = SimGpu::new();
    let mut s = vec![noisy(&gpu, 0.05, 2.0, 4)];
    let mut timers = vec![Some(gpu.timer(0.97))];
    let t = interleaved(&gpu, &mut s, &mut timers, &opts());
    let e = t[0].estimate.expect("estimate");
    assert!(
        e.rel < 0.03,
        "the interval must be narrower than the bias: {e:?}"
    );
    assert_eq!(t[0].verdict.timing_source, TimingSource::CpuFinish);
    let note = t[0].verdict.note.clone().expect("a reason");
    assert!(note.contains("more than the run's interval"), "{note}");
    // Not dropped: still pipelined, the result is the wall clock's.
    assert_eq!(s[0].finishes as usize, t[0].rounds.len());
    assert!(t[0].gpu_s.is_some());
    assert!((mean_vs_wall(&t[0]) - 1.0).abs() < 1e-9);
}

#[test]
fn a_dropped_timer_restarts_the_scene_on_one_clock() {
    let gpu = SimGpu::new();
    // 1 ms to submit, 2 ms on the GPU: 2 ms a frame pipelined, 3 ms finished one by one.
    let mut s = vec![SimScene::constant(&gpu, 1.0, 2.0)];
    // Right for the first second, then 30 % of the true time: no longer a timer of this GPU.
    let mut timers = vec![Some(gpu.timer_with(|t| if t < 1.0 { 1.0 } else { 0.3 }))];
    let t = interleaved(&gpu, &mut s, &mut timers, &opts());
    let st = &t[0];
    assert_eq!(st.verdict.timing_source, TimingSource::CpuFinish);
    let note = st.verdict.note.clone().expect("a reason");
    assert!(note.contains("GPU timer dropped"), "{note}");
    assert!(st.discarded_s >= 1.0, "{}", st.discarded_s);
    assert_eq!(st.gpu_s, None);
    // Every round of the result was timed the same way: finished frames of 3 ms.
    for r in &st.rounds {
        let m = r.total_ms / r.frames as f64;
        assert!((m - 3.0).abs() < 0.01, "round mean {m}: {:?}", st.rounds);
        assert!(r.t_mid_s > 1.0, "a round from before the drop: {r:?}");
    }
    let e = st.estimate.expect("estimate");
    assert!((e.mean - 3.0).abs() < 0.01, "{}", e.mean);
    assert!((mean_vs_wall(st) - 1.0).abs() < 1e-9);
    // The restarted scene met the stopping rule on its own rounds (constant frames reach the
    // target after `min_rounds`).
    assert!(st.rounds.len() >= opts().min_rounds, "{}", st.rounds.len());
    // After the restart every frame was finished on its own.
    assert!(
        s[0].finishes >= st.frames,
        "{} of {}",
        s[0].finishes,
        st.frames
    );
}

#[test]
fn a_plausible_but_wrong_timer_is_kept_but_never_labels_the_result() {
    // From the start a 60 % timer: within what the warm-up accepts, so not dropped, but far
    // outside the interval.
    let gpu = SimGpu::new();
    let mut s = vec![noisy(&gpu, 0.05, 2.0, 5)];
    let mut timers = vec![Some(gpu.timer(0.6))];
    let t = interleaved(&gpu, &mut s, &mut timers, &opts());
    assert_eq!(t[0].verdict.timing_source, TimingSource::CpuFinish);
    assert_eq!(t[0].verdict.bound, Some(Bound::Gpu));
    assert!((mean_vs_wall(&t[0]) - 1.0).abs() < 1e-9);
}

#[test]
fn a_cpu_bound_scene_says_cpu_and_reports_wall_clock_frames() {
    let gpu = SimGpu::new();
    // Submitting takes 1 ms, the GPU 0.3 ms: the timer is right but the CPU is the limit.
    let mut s = vec![SimScene::constant(&gpu, 1.0, 0.3)];
    let mut timers = vec![Some(gpu.timer(1.0))];
    let t = interleaved(&gpu, &mut s, &mut timers, &opts());
    assert_eq!(t[0].verdict.bound, Some(Bound::Cpu));
    assert_eq!(t[0].verdict.timing_source, TimingSource::CpuFinish);
    assert!((mean_vs_wall(&t[0]) - 1.0).abs() < 1e-9);
    // Without a timer the submission share tells the same.
    let gpu = SimGpu::new();
    let mut s = vec![SimScene::constant(&gpu, 1.0, 0.3)];
    let t = interleaved(&gpu, &mut s, &mut [None], &opts());
    assert_eq!(t[0].verdict.bound, Some(Bound::Cpu));
}

#[test]
fn a_cpu_bound_scene_whose_timer_spans_the_gpus_idle_waits_still_says_cpu() {
    // 2 ms to submit in 16 flushes, 0.5 ms of GPU work: the GPU is busy a quarter of the time,
    // but its timer spans from the first flush to the last and reads close to the wall clock.
    let gpu = SimGpu::new();
    let mut s = vec![SimScene::constant(&gpu, 2.0, 0.5).with_flushes(16)];
    let mut timers = vec![Some(gpu.timer(1.0))];
    let t = interleaved(&gpu, &mut s, &mut timers, &opts());
    let timer_share = t[0].gpu_s.expect("timer kept") / t[0].wall_s;
    let busy_share = gpu.busy_s() / gpu.now_s();
    assert!(
        timer_share > 0.9,
        "the simulated timer spans the idle waits: {timer_share}"
    );
    assert!(busy_share < 0.35, "{busy_share}");
    assert_eq!(t[0].verdict.bound, Some(Bound::Cpu));
    assert_eq!(t[0].verdict.timing_source, TimingSource::CpuFinish);
}

/// Median and mean of `xs`.
fn median_and_mean(xs: &[f64]) -> (f64, f64) {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2], xs.iter().sum::<f64>() / xs.len() as f64)
}

#[test]
fn a_steady_gpu_bound_scene_has_its_median_at_its_mean() {
    // 0.05 ms to submit, a steady 2 ms on the GPU, and a driver whose timer read waits for all
    // the work queued: the gaps between frame starts come as one wait of six frames and five
    // bare submissions. The frames themselves all take 2 ms.
    let gpu = SimGpu::new();
    let mut s = vec![SimScene::constant(&gpu, 0.05, 2.0)];
    let mut timers = vec![Some(gpu.timer(1.0).waiting_for_all())];
    let t = interleaved(&gpu, &mut s, &mut timers, &opts());
    assert_eq!(t[0].verdict.timing_source, TimingSource::GpuTimer);
    assert_eq!(t[0].verdict.bound, Some(Bound::Gpu));
    // The wall-clock gaps (what the percentiles came from before): median a submission.
    let (gap_median, gap_mean) = median_and_mean(&t[0].samples_ms);
    assert!(gap_median < 0.2 * gap_mean, "{gap_median} {gap_mean}");
    // The frames' own times: median = mean = 2 ms, same count and sum as the wall clock's.
    let (median, mean) = median_and_mean(&t[0].frame_times_ms);
    assert_eq!(t[0].frame_times_ms.len(), t[0].samples_ms.len());
    assert!((mean / gap_mean - 1.0).abs() < 1e-9, "{mean} {gap_mean}");
    assert!(
        (median / mean - 1.0).abs() < 0.02,
        "median {median} mean {mean}"
    );
    assert!((median - 2.0).abs() < 0.05, "{median}");
    // Where frames are finished one by one, or the CPU is the limit, the percentiles come from
    // the wall clock's samples unchanged.
    let gpu = SimGpu::new();
    let mut s = vec![SimScene::constant(&gpu, 1.0, 0.3)];
    let mut timers = vec![Some(gpu.timer(1.0).waiting_for_all())];
    let t = interleaved(&gpu, &mut s, &mut timers, &opts());
    assert_eq!(t[0].verdict.bound, Some(Bound::Cpu));
    assert_eq!(t[0].frame_times_ms, t[0].samples_ms);
    let gpu = SimGpu::new();
    let mut s = vec![SimScene::constant(&gpu, 0.05, 2.0)];
    let t = interleaved(&gpu, &mut s, &mut [None], &opts());
    assert_eq!(t[0].frame_times_ms, t[0].samples_ms);
}

#[test]
fn the_bound_is_judged_per_stretch() {
    // CPU-bound for the first 60 % of the scene's time (1 ms to submit, 0.3 ms on the GPU),
    // GPU-bound after it (0.02 ms, 2 ms). Over the whole scene submission takes 60 % and the
    // timer about as much: totals cannot say; most stretches were CPU-bound.
    let gpu = SimGpu::new();
    let switch = 0.6 * MAX_TIME_S;
    let mut s = vec![SimScene::new(
        &gpu,
        Box::new(move |t, _| if t < switch { 1.0 } else { 0.02 }),
        Box::new(move |t, _| if t < switch { 0.3 } else { 2.0 }),
    )];
    let mut timers = vec![Some(gpu.timer(1.0))];
    let t = interleaved(&gpu, &mut s, &mut timers, &opts());
    assert_eq!(t[0].verdict.bound, Some(Bound::Cpu), "{:?}", t[0].verdict);
    let note = t[0].verdict.note.clone().expect("a note");
    assert!(note.contains("bound judged per stretch"), "{note}");
}

/// Coverage of the true mean and how the scenes stopped, with `o`, over 300 seeds × 3 scenes:
/// (coverage, share stopped at the target, median measured seconds).
fn early_stopping(drift: Drift, o: &MeasureOptions) -> (f64, f64, f64) {
    let (mut hits, mut n, mut stopped) = (0u32, 0u32, 0u32);
    let mut times = Vec::new();
    for seed in 0..300 {
        let drift = match drift {
            Drift::Wander(_) => Drift::Wander(seed),
            d => d,
        };
        let gpu = SimGpu::new();
        let mut s = scenes(&gpu, drift, seed);
        let mut timers: Vec<Option<SimTimer>> = vec![None, None, None];
        let t = interleaved(&gpu, &mut s, &mut timers, o);
        for (k, st) in t.iter().enumerate() {
            // Wander's expected factor is 1 (see `Drift::long_run_factor`).
            let want = BASE_MS[k] + 0.02;
            let e = st.estimate.expect("estimate");
            n += 1;
            stopped += u32::from(st.reached_target);
            hits += u32::from((e.mean - want).abs() <= e.half_width);
            times.push(st.wall_s);
        }
    }
    times.sort_by(f64::total_cmp);
    let cover = f64::from(hits) / f64::from(n);
    let share = f64::from(stopped) / f64::from(n);
    let median_s = times[times.len() / 2];
    eprintln!(
        "early stopping, {drift:?}: {:.1}% stopped at the target, median {median_s:.2} s, coverage {:.1}%",
        share * 100.0,
        cover * 100.0
    );
    (cover, share, median_s)
}

#[test]
fn early_stopping_with_a_reachable_target_keeps_its_coverage() {
    // A target a few seconds of frames reach: scenes stop early, and their intervals must
    // still hold the true mean at least as often as a 95 % interval should (900 scenes: 99.7 %
    // with the confirmation rounds). On this stationary source even stopping at the moment
    // the target is met keeps that (96.0 %): the bias that moment adds shows on a wandering
    // machine, which the next test checks.
    let o = reachable_target();
    let (cover, share, median_s) = early_stopping(Drift::None, &o);
    assert!(share >= 0.95, "{:.1}% stopped", share * 100.0);
    assert!(median_s < 0.5 * o.max_time_s, "{median_s}");
    assert!(cover >= 0.95, "coverage {:.1}%", cover * 100.0);
}

/// On a machine whose speed wanders on every time scale, a shorter run sees less of the slow
/// wander, so coverage falls with run length whatever the rule; what the stopping rule must not
/// add is a bias of its own — stopped runs should cover as well as runs of the same (median)
/// length that never look at their interval. Stopping at the moment the target was met did not
/// (74 % against 85 %): that moment is chosen where the interval happens to be narrow, where a
/// slow wave is flat at its crest. Asking the target to hold again for 1.5× as long (a second
/// look) did not either (82 % against 97 %). Running as many rounds again whatever happens and
/// reporting the widest interval since the target was met does.
#[test]
fn early_stopping_adds_no_bias_on_a_wandering_machine() {
    let o = reachable_target();
    let (cover, _, median_s) = early_stopping(Drift::Wander(0), &o);
    let fixed = MeasureOptions {
        target_rel_error: 1e-9,
        min_time_s: median_s,
        max_time_s: median_s,
        ..o
    };
    let (fixed_cover, _, _) = early_stopping(Drift::Wander(0), &fixed);
    assert!(
        cover >= fixed_cover - 0.03,
        "stopped runs covered {:.1}%, runs of the same length {:.1}%",
        cover * 100.0,
        fixed_cover * 100.0
    );
}
