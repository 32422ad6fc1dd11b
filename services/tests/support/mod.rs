//! What the service's tests share: a store per database (SQLite always; PostgreSQL when
//! GONIO_TEST_POSTGRES_URL is set, each test in its own database), and bounded waits.
#![allow(dead_code)]

use gonio_service::store::{Store, StoreOptions};
use std::path::PathBuf;
use std::time::Duration;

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

pub const BOUND: Duration = Duration::from_secs(120);

/// Polls `f` until it yields Some, at most BOUND.
pub async fn eventually<T, F, Fut>(what: &str, mut f: F) -> T
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Option<T>>,
{
    let start = std::time::Instant::now();
    loop {
        if let Some(v) = f().await {
            return v;
        }
        assert!(start.elapsed() < BOUND, "waited too long for {what}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// A service on a free loopback port, in this process, with tokens of every scope.
pub struct Running {
    pub base: String,
    pub store: Store,
    pub tokens: std::collections::BTreeMap<&'static str, String>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<()>>,
}

impl Running {
    pub fn client(&self, scope: &str) -> gonio_service::client::Client {
        gonio_service::client::Client::new(&self.base, &self.tokens[scope])
    }

    pub async fn stop(mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.task.take() {
            let _ = tokio::time::timeout(Duration::from_secs(10), t).await;
        }
    }
}

pub fn gonio_instrument(id: &str, extra: &str) -> String {
    format!(
        "[[instrument]]\nid = \"{id}\"\nkind = \"goniophotometer\"\nport = \"sim://goniophotometer\"\nsettings = {{ sim_speed = 2000.0{extra} }}\n"
    )
}

pub async fn start(database: &str, instruments_toml: &str) -> Running {
    use gonio_service::auth::{Scope, create_token};
    let toml = format!("listen = \"127.0.0.1:0\"\ndatabase = \"{database}\"\n{instruments_toml}");
    let settings = gonio_service::config::Settings::from_toml(&toml, "test.toml").unwrap();
    let service = gonio_service::serve::Service::start(&settings)
        .await
        .unwrap();
    let addr = service.local_addr().unwrap();
    let store = service.app.store.clone();
    let mut tokens = std::collections::BTreeMap::new();
    for (name, scope) in [
        ("read", Scope::Read),
        ("operate", Scope::Operate),
        ("certify", Scope::Certify),
        ("admin", Scope::Admin),
    ] {
        tokens.insert(name, create_token(&store, name, &[scope]).await.unwrap().1);
    }
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let task = tokio::spawn(async move {
        let _ = service
            .run(async {
                let _ = rx.await;
            })
            .await;
    });
    Running {
        base: format!("http://{addr}"),
        store,
        tokens,
        stop: Some(tx),
        task: Some(task),
    }
}

/// A small BSDF plan: two incident directions, a 30 degree first pass over the sphere.
pub fn small_plan() -> serde_json::Value {
    serde_json::json!({
        "bsdf": {
            "incident": [{"theta_deg": 0.0, "phi_deg": 0.0}, {"theta_deg": 40.0, "phi_deg": 90.0}],
            "coverage": "sphere",
            "step_deg": 30.0,
            "chunk_points": 8
        }
    })
}
