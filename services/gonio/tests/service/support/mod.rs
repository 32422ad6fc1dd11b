//! What the service's tests share: a store per database (SQLite always; PostgreSQL when
//! GONIO_TEST_POSTGRES_URL is set, each test in its own database), and bounded waits.
#![allow(dead_code)]

pub mod webdriver;

use gonio_store::Store;
use std::time::Duration;

pub use gonio_store::testing::*;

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
    pub fn client(&self, scope: &str) -> gonio_client::Client {
        gonio_client::Client::new(&self.base, &self.tokens[scope])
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
    let toml = format!("listen = \"127.0.0.1:0\"\ndatabase = \"{database}\"\n{instruments_toml}");
    start_with(&gonio_service::config::Settings::from_toml(&toml, "test.toml").unwrap()).await
}

/// The service of `settings`, as [`start`] runs it.
pub async fn start_with(settings: &gonio_service::config::Settings) -> Running {
    use gonio_service::auth::{Scope, create_token};
    let service = gonio_service::serve::Service::start(settings)
        .await
        .unwrap();
    let base = service.base_url().unwrap();
    let store = service.app.store.clone();
    let mut tokens = std::collections::BTreeMap::new();
    for (name, scope) in [
        ("read", Scope::Read),
        ("operate", Scope::Operate),
        ("certify", Scope::Certify),
        ("admin", Scope::Admin),
    ] {
        tokens.insert(
            name,
            create_token(&store, name, &[scope], None).await.unwrap().1,
        );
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
        base,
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
