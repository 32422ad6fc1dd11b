//! Starting the service: open the store (migrations applied), recover interrupted runs, start the
//! instrument actors and the scheduler, and serve the API until shutdown.

use crate::api::{self, App};
use crate::config::Settings;
use crate::events::EventHub;
use crate::instruments::Lab;
use crate::store::{Store, StoreError, StoreOptions};

#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error(transparent)]
    Store(#[from] StoreError),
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
        let hub = EventHub::default();
        let lab = Lab::start(store.clone(), hub.clone(), settings.instruments.clone()).await?;
        let listener = tokio::net::TcpListener::bind(&settings.listen)
            .await
            .map_err(|source| ServeError::Listen {
                addr: settings.listen.clone(),
                source,
            })?;
        Ok(Service {
            app: App { store, hub, lab },
            listener,
        })
    }

    pub fn local_addr(&self) -> std::io::Result<std::net::SocketAddr> {
        self.listener.local_addr()
    }

    pub async fn run(
        self,
        shutdown: impl std::future::Future<Output = ()> + Send + 'static,
    ) -> std::io::Result<()> {
        let router = api::router(self.app);
        axum::serve(self.listener, router)
            .with_graceful_shutdown(shutdown)
            .await
    }
}
