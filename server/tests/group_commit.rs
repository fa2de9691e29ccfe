//! The group commit on both engines: runs submitted together share a transaction, are checked
//! against each other and against the stored runs, a run the database refuses fails alone, and
//! the summaries equal a rebuild from scratch however the batches fell.

mod engines;

use glperf_server::db::ingest::{insert_run, rebuild_summaries, summary_snapshot, Inserted};
use glperf_server::db::Store;
use glperf_server::error::Error;
use glperf_server::with_pool;

async fn count(db: &Store, table: &str) -> i64 {
    with_pool!(db, p => sqlx::query_scalar(&format!("SELECT COUNT(*) FROM {table}"))
        .fetch_one(p)
        .await)
    .expect("count")
}

async fn equals_rebuild(db: &Store) {
    let incremental = summary_snapshot(db).await.expect("rows");
    assert!(!incremental.is_empty());
    rebuild_summaries(db).await.expect("rebuild");
    assert_eq!(summary_snapshot(db).await.expect("rows"), incremental);
}

both_engines!(one_batch_checks_runs_against_each_other);
async fn one_batch_checks_runs_against_each_other(db: Store) {
    let mut runs = glperf_shared::fixture::realistic_runs(3, 11);
    let run = runs.remove(0);
    let mut other = run.clone();
    other.agent_version = format!("{}-other", other.agent_version);
    let (a, b, c, d, e) = tokio::join!(
        insert_run(&db, &run),
        insert_run(&db, &run),
        insert_run(&db, &other),
        insert_run(&db, &runs[0]),
        insert_run(&db, &runs[1]),
    );
    // Whichever body of the id was stored first, the other body's submissions are conflicts
    // and a second submission of the stored body is a retry.
    let conflict = |r: &Result<Inserted, Error>| matches!(r, Err(Error::Conflict(_)));
    let created = |r: &Result<Inserted, Error>| matches!(r, Ok(Inserted::Created));
    if created(&c) {
        assert!(conflict(&a) && conflict(&b), "{a:?} {b:?}");
    } else {
        assert!(conflict(&c), "{c:?}");
        let mut ab = [a.as_ref().ok().copied(), b.as_ref().ok().copied()];
        ab.sort_by_key(|x| format!("{x:?}"));
        assert_eq!(
            ab,
            [Some(Inserted::Created), Some(Inserted::Unchanged)],
            "{a:?} {b:?}"
        );
    }
    assert_eq!(d.expect("d"), Inserted::Created);
    assert_eq!(e.expect("e"), Inserted::Created);
    assert_eq!(count(&db, "runs").await, 3);
    equals_rebuild(&db).await;
    assert_eq!(
        insert_run(&db, &runs[0]).await.expect("retry"),
        Inserted::Unchanged
    );
}

both_engines!(a_bad_run_fails_alone);
async fn a_bad_run_fails_alone(db: Store) {
    let runs = glperf_shared::fixture::realistic_runs(4, 12);
    let mut bad = runs[3].clone();
    let twice = bad.scenes[0].clone();
    bad.scenes.push(twice);
    let (a, b, c, d) = tokio::join!(
        insert_run(&db, &runs[0]),
        insert_run(&db, &bad),
        insert_run(&db, &runs[1]),
        insert_run(&db, &runs[2]),
    );
    assert!(b.is_err(), "{b:?}");
    for r in [a, c, d] {
        assert_eq!(r.expect("good run"), Inserted::Created);
    }
    assert_eq!(count(&db, "runs").await, 3);
    let scenes: usize = runs[..3].iter().map(|r| r.scenes.len()).sum();
    assert_eq!(count(&db, "scene_results").await, scenes as i64);
    equals_rebuild(&db).await;
}

// Many runs of few GPUs from many clients at once: batches of several runs of one group, groups
// read once and then kept, and still every summary equals a rebuild.
both_engines!(concurrent_batches_keep_summaries_exact);
async fn concurrent_batches_keep_summaries_exact(db: Store) {
    let runs = glperf_shared::fixture::realistic_runs(300, 13);
    let mut tasks = Vec::new();
    for chunk in runs.chunks(10) {
        let (db, chunk) = (db.clone(), chunk.to_vec());
        tasks.push(tokio::spawn(async move {
            for run in &chunk {
                assert_eq!(
                    insert_run(&db, run).await.expect("insert"),
                    Inserted::Created
                );
            }
        }));
    }
    for t in tasks {
        t.await.expect("client");
    }
    assert_eq!(count(&db, "runs").await, 300);
    equals_rebuild(&db).await;
}
