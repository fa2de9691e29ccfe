//! The incremental summaries (quantiles moved from their previous ranks) against a brute-force
//! computation over all values, through groups large enough to leave the OFFSET path, with ties,
//! failed scenes and interleaved groups.

mod api_support;
mod engines;

use api_support::*;
use glperf_server::db::api::SceneSummary;
use glperf_server::db::ingest::{insert_run, rebuild_summaries};
use glperf_server::db::Store;

/// Type-7 quantile of sorted values.
fn quantile(sorted: &[f64], p: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * p;
    let lo = h.floor() as usize;
    let frac = h - lo as f64;
    match sorted.get(lo + 1) {
        Some(next) if frac > 0.0 => sorted[lo] + frac * (next - sorted[lo]),
        _ => sorted[lo],
    }
}

/// xorshift64*: reproducible values without another dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

async fn summary(pool: &Store, renderer: &str, scene: i64) -> SceneSummary {
    // The identity of the machine the runs came from (a software renderer's includes its CPU).
    let slug =
        glperf_server::db::gpu_identity(&run_with(renderer, SUITE_A, Vec::new()).machine).slug;
    glperf_server::with_pool!(pool, p => sqlx::query_as(
        "SELECT s.scene, s.runs, s.failed_runs, s.median_fps, s.q1_fps, s.q3_fps, s.best_fps,
                s.best_run_id, s.median_frame_ms
         FROM gpu_scene_summary s JOIN gpus g ON g.id = s.gpu_id
         WHERE g.slug = $1 AND s.suite_version = $2 AND s.scene = $3",
    )
    .bind(slug)
    .bind(SUITE_A)
    .bind(scene)
    .fetch_one(p)
    .await)
    .expect("summary row")
}

fn close(got: Option<f64>, expected: f64, what: &str, n: usize) {
    let got = got.unwrap_or_else(|| panic!("{what} missing at n = {n}"));
    assert!(
        (got - expected).abs() <= 1e-9 * expected.abs().max(1.0),
        "{what} at n = {n}: got {got}, expected {expected}"
    );
}

both_engines!(incremental_quantiles_match_brute_force);
async fn incremental_quantiles_match_brute_force(pool: Store) {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    // Two GPUs interleaved, so each group's anchors see other groups' rows around them.
    let gpus = [GTX480, LLVMPIPE];
    let mut fps: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    let mut failed = [0i64; 2];
    for i in 0..400usize {
        let g = i % 2;
        // A third of the values from a small set, so ties are common; the rest spread out.
        let value = if rng.below(3) == 0 {
            [10.0, 20.0, 40.0][rng.below(3) as usize]
        } else {
            1.0 + rng.below(100_000) as f64 / 100.0
        };
        let scene3 = if rng.below(10) == 0 {
            failed[g] += 1;
            failed_scene(3)
        } else {
            fps[g].push(value);
            ok_scene(3, value)
        };
        let run = run_with(gpus[g], SUITE_A, vec![ok_scene(1, 50.0), scene3]);
        insert_run(&pool, &run).await.expect("insert");

        let n = fps[g].len();
        if n == 0 || (i % 7 != 0 && i < 390) {
            continue;
        }
        let mut sorted = fps[g].clone();
        sorted.sort_by(f64::total_cmp);
        let s = summary(&pool, gpus[g], 3).await;
        assert_eq!(s.runs, n as i64);
        assert_eq!(s.failed_runs, failed[g]);
        close(s.median_fps, quantile(&sorted, 0.5), "median", n);
        close(s.q1_fps, quantile(&sorted, 0.25), "q1", n);
        close(s.q3_fps, quantile(&sorted, 0.75), "q3", n);
        close(s.best_fps, sorted[n - 1], "best", n);
        // Frame ms medians are 1000 / fps: their median is taken over those values.
        let mut ms: Vec<f64> = sorted.iter().map(|f| 1000.0 / f).collect();
        ms.sort_by(f64::total_cmp);
        close(s.median_frame_ms, quantile(&ms, 0.5), "median frame ms", n);
    }
    assert!(
        fps[0].len() > 150 && fps[1].len() > 150,
        "groups left the OFFSET path"
    );
    let s = summary(&pool, GTX480, 1).await;
    assert_eq!(s.runs, 200);
    close(s.median_fps, 50.0, "constant median", 200);

    // A rebuild from scratch (OFFSET walks) agrees with what ingest maintained, and ingest
    // carries on correctly from the rebuilt anchors.
    let before = summary(&pool, LLVMPIPE, 3).await;
    let groups = rebuild_summaries(&pool).await.expect("rebuild");
    assert_eq!(groups, 4, "two GPUs x scenes 1 and 3");
    let after = summary(&pool, LLVMPIPE, 3).await;
    assert_eq!(format!("{before:?}"), format!("{after:?}"));
    for value in [0.5, 5000.0, 20.0] {
        fps[1].push(value);
        let run = run_with(LLVMPIPE, SUITE_A, vec![ok_scene(3, value)]);
        insert_run(&pool, &run).await.expect("insert");
    }
    let mut sorted = fps[1].clone();
    sorted.sort_by(f64::total_cmp);
    let s = summary(&pool, LLVMPIPE, 3).await;
    let n = sorted.len();
    close(
        s.median_fps,
        quantile(&sorted, 0.5),
        "median after rebuild",
        n,
    );
    close(s.q1_fps, quantile(&sorted, 0.25), "q1 after rebuild", n);
    close(s.q3_fps, quantile(&sorted, 0.75), "q3 after rebuild", n);
    close(s.best_fps, 5000.0, "best after rebuild", n);
}
