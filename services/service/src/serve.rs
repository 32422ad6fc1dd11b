//! Starting the service: open the store (migrations applied), recover interrupted runs, start the
//! instrument actors and the scheduler, and serve the API until shutdown.

use crate::api::{self, App};
use crate::config::Settings;
use crate::events::EventHub;
use crate::instruments::Lab;
use gonio_store::{Store, StoreError, StoreOptions};
use gonio_workers::worker::{Worker, WorkerEvent, WorkerOptions};

#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("signing key: {0}")]
    Key(#[from] gonio_workers::certify::CertError),
    #[error("listening on {addr}: {source}")]
    Listen {
        addr: String,
        #[source]
        source: std::io::Error,
    },
}

/// A started service.
#[derive(Debug)]
pub struct Service {
    pub app: App,
    pub listener: tokio::net::TcpListener,
    /// In-process fit and generate workers, started by [`Service::run`].
    pub workers: Vec<Worker>,
}

impl Service {
    pub async fn start(settings: &Settings) -> Result<Service, ServeError> {
        let store = Store::connect(&settings.database, &StoreOptions::default()).await?;
        let here: Vec<String> = settings.instruments.iter().map(|i| i.id.clone()).collect();
        let recovered = store.recover_interrupted(&here).await?;
        for s in &recovered {
            tracing::warn!(
                scan_id = s.id,
                chunks = s.chunks_done,
                points = s.points_done,
                "interrupted scan found; it resumes from its last checkpoint"
            );
        }
        let key = match &settings.signing_key {
            Some(p) => Some(std::sync::Arc::new(gonio_workers::certify::LabKey::read(
                std::path::Path::new(p),
            )?)),
            None => None,
        };
        let workers = (0..settings.workers)
            .map(|i| {
                let mut options = WorkerOptions::new(&format!("serve-{i}"));
                options.lease = std::time::Duration::from_millis(settings.job_lease_ms.max(100));
                Worker {
                    store: store.clone(),
                    options,
                }
            })
            .collect();
        let hub = EventHub::default();
        let lab = Lab::start(store.clone(), hub.clone(), settings.instruments.clone()).await?;
        tokio::spawn(crate::scheduler::run(store.clone(), lab.clone()));
        let listener = tokio::net::TcpListener::bind(&settings.listen)
            .await
            .map_err(|source| ServeError::Listen {
                addr: settings.listen.clone(),
                source,
            })?;
        Ok(Service {
            app: App {
                store,
                hub,
                lab,
                key,
            },
            listener,
            workers,
        })
    }

    pub fn local_addr(&self) -> std::io::Result<std::net::SocketAddr> {
        self.listener.local_addr()
    }

    pub async fn run(
        self,
        shutdown: impl std::future::Future<Output = ()> + Send + 'static,
    ) -> std::io::Result<()> {
        let (stop, stopped) = tokio::sync::watch::channel(false);
        let tasks: Vec<_> = self
            .workers
            .into_iter()
            .map(|w| {
                let stopped = stopped.clone();
                tokio::spawn(w.run(stopped, |e| {
                    if let WorkerEvent::Finished { job, outcome, elapsed } = e {
                        tracing::info!(job = job.id, kind = %job.kind, ?outcome, ?elapsed, "job finished");
                    }
                }))
            })
            .collect();
        let router = api::router(self.app);
        let served = axum::serve(self.listener, router)
            .with_graceful_shutdown(shutdown)
            .await;
        let _ = stop.send(true);
        for t in tasks {
            // A job in progress is left to its lease: another worker redoes it.
            t.abort();
        }
        served
    }
}
