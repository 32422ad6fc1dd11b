//! Throwaway databases for tests (the `testing` feature): a store per dialect, SQLite always and
//! PostgreSQL when `GONIO_TEST_POSTGRES_URL` names a server, each test in its own database.
//! Messages go to stderr because this runs inside tests, never in the service.
#![allow(clippy::print_stderr)]

use crate::{Store, StoreOptions};
use std::path::PathBuf;

pub const POSTGRES_VAR: &str = "GONIO_TEST_POSTGRES_URL";

/// A fresh scratch directory for one test.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gonio-svc-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub fn sqlite_url(name: &str) -> String {
    format!("sqlite://{}", scratch(name).join("gonio.db").display())
}

/// A fresh PostgreSQL database named after the test, or None (with a note) when no server is set.
pub async fn postgres_url(name: &str) -> Option<String> {
    let Ok(base) = std::env::var(POSTGRES_VAR) else {
        eprintln!("note: {POSTGRES_VAR} is unset; the PostgreSQL half of {name} is skipped");
        return None;
    };
    use sqlx::Executor;
    sqlx::any::install_default_drivers();
    let db = format!("gonio_t_{}_{}", name.replace('-', "_"), std::process::id());
    let mut admin = sqlx::AnyConnection::connect_with_url(&base).await;
    let conn = admin.as_mut().expect("connect to the test PostgreSQL");
    // Databases of this test left by earlier runs (other process ids) go first, so they do not
    // pile up on a machine that runs the suite again and again.
    let stale: Vec<String> = sqlx::query_scalar(&format!(
        "SELECT datname::text FROM pg_database WHERE datname ~ '^gonio_t_{}_[0-9]+$'",
        name.replace('-', "_")
    ))
    .fetch_all(&mut *conn)
    .await
    .unwrap_or_default();
    for old in stale {
        let _ = conn
            .execute(format!("DROP DATABASE IF EXISTS {old} WITH (FORCE)").as_str())
            .await;
    }
    conn.execute(format!("DROP DATABASE IF EXISTS {db}").as_str())
        .await
        .unwrap();
    conn.execute(format!("CREATE DATABASE {db}").as_str())
        .await
        .unwrap();
    let (head, _) = base.rsplit_once('/').expect("a database in the URL");
    Some(format!("{head}/{db}"))
}

trait ConnectUrl: Sized {
    async fn connect_with_url(url: &str) -> Result<Self, sqlx::Error>;
}

impl ConnectUrl for sqlx::AnyConnection {
    async fn connect_with_url(url: &str) -> Result<Self, sqlx::Error> {
        use sqlx::Connection;
        sqlx::AnyConnection::connect(url).await
    }
}

/// The stores a store test runs against: ("sqlite", ...) and, when set up, ("postgres", ...).
pub async fn stores(name: &str) -> Vec<(&'static str, Store)> {
    let mut out = vec![(
        "sqlite",
        Store::connect(&sqlite_url(name), &StoreOptions::default())
            .await
            .expect("open sqlite"),
    )];
    if let Some(url) = postgres_url(name).await {
        out.push((
            "postgres",
            Store::connect(&url, &StoreOptions::default())
                .await
                .expect("open postgres"),
        ));
    }
    out
}
