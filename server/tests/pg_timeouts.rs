//! A PostgreSQL database that stalls is answered 503, as one that is down: every session of
//! the server's pool carries `statement_timeout`, `lock_timeout` and
//! `idle_in_transaction_session_timeout` (`glperf_server::db::postgres::SessionTimeouts`), so a
//! request blocked by another session's lock gets its answer within the lock timeout, and its
//! backend stops waiting too. PostgreSQL only (see `engines` for when it is skipped).

mod api_support;
mod engines;

use api_support::*;
use axum::http::StatusCode;
use glperf_server::db::postgres::{self, Ingest, SessionTimeouts};
use sqlx::postgres::PgConnectOptions;
use std::str::FromStr;
use std::time::{Duration, Instant};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lock_held_elsewhere_is_answered_503_within_the_lock_timeout() {
    let Some(url) = engines::postgres_url() else {
        return;
    };
    let schema = format!("test_{}", uuid::Uuid::new_v4().simple());
    let admin = sqlx::postgres::PgPoolOptions::new()
        .max_connections(2)
        .connect(&url)
        .await
        .expect("connect");
    sqlx::query(&format!("CREATE SCHEMA \"{schema}\""))
        .execute(&admin)
        .await
        .expect("schema");
    let options = PgConnectOptions::from_str(&url)
        .expect("URL")
        .options([("search_path", schema.as_str())]);
    let timeouts = SessionTimeouts {
        statement: Duration::from_secs(3),
        lock: Duration::from_millis(400),
        idle_in_transaction: Duration::from_secs(5),
    };
    let db = postgres::open_configured(options, &url, Ingest::default(), timeouts)
        .await
        .expect("open");
    let pool = db.as_postgres().expect("PostgreSQL");
    let shown: Vec<String> = sqlx::query_scalar(
        "SELECT current_setting(name) FROM unnest(ARRAY['statement_timeout', 'lock_timeout',
                'idle_in_transaction_session_timeout']) AS name",
    )
    .fetch_all(pool)
    .await
    .expect("settings");
    assert_eq!(
        shown,
        ["3s", "400ms", "5s"],
        "every session has the timeouts"
    );

    let app = router(&db);
    let stored = sample_run();
    assert_eq!(post_run(&app, &stored).await.status, StatusCode::CREATED);

    // Another session (a migration, a VACUUM FULL, an operator's open transaction) holds the
    // runs table.
    let mut holder = admin.begin().await.expect("begin");
    sqlx::query(&format!(
        "LOCK TABLE \"{schema}\".runs IN ACCESS EXCLUSIVE MODE"
    ))
    .execute(&mut *holder)
    .await
    .expect("lock");
    for path in [
        "/api/v1/runs".to_owned(),
        format!("/api/v1/runs/{}", stored.id),
    ] {
        let start = Instant::now();
        let r = get(&app, &path).await;
        let took = start.elapsed();
        assert_eq!(
            r.status,
            StatusCode::SERVICE_UNAVAILABLE,
            "{path}: {}",
            r.text
        );
        assert_eq!(r.json["error"]["code"], "unavailable", "{path}");
        assert!(
            took < Duration::from_secs(2),
            "{path} answered after {took:?}"
        );
    }
    let start = Instant::now();
    let r = post_run(&app, &sample_run()).await;
    assert_eq!(r.status, StatusCode::SERVICE_UNAVAILABLE, "{}", r.text);
    assert!(
        start.elapsed() < Duration::from_secs(3),
        "{:?}",
        start.elapsed()
    );
    holder.rollback().await.expect("release");

    // Released: answered again.
    assert_eq!(get(&app, "/api/v1/runs").await.status, StatusCode::OK);
    db.close().await;
    sqlx::query(&format!("DROP SCHEMA \"{schema}\" CASCADE"))
        .execute(&admin)
        .await
        .expect("drop");
    admin.close().await;
}
