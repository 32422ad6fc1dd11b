//! Starting the service: open the store (migrations applied), recover interrupted runs, start the
//! instrument actors and the scheduler, and serve the API until shutdown.
//!
//! Connections are served by hyper directly (HTTP/1 and HTTP/2), so a client that sends its
//! headers too slowly is dropped (`header_read_timeout_ms`). Shutdown stops taking connections,
//! lets every running scan commit the chunk it is in (the next start resumes it from there) and
//! open requests finish, within `shutdown_grace_ms`.

use crate::api::{self, App};
use crate::config::Settings;
use crate::events::EventHub;
use crate::instruments::Lab;
use gonio_store::{Store, StoreError, StoreOptions};
use gonio_workers::worker::{Worker, WorkerEvent, WorkerOptions};
use std::time::Duration;

#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("signing key: {0}")]
    Key(#[from] gonio_workers::certify::CertError),
    #[error("tls: {0}")]
    Tls(#[from] crate::tls::TlsError),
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
    pub limits: Limits,
    /// TLS on every connection, when gonio.toml has `[tls]`.
    pub tls: Option<crate::tls::Tls>,
}

/// What bounds a connection, a request and the shutdown.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub header_read_timeout: Duration,
    pub request_timeout: Duration,
    pub shutdown_grace: Duration,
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
        let tls = settings
            .tls
            .as_ref()
            .map(crate::tls::acceptor)
            .transpose()?;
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
                console: crate::console::ConsoleState {
                    secure_cookies: tls.is_some(),
                    ..Default::default()
                },
            },
            listener,
            workers,
            tls,
            limits: Limits {
                header_read_timeout: Duration::from_millis(settings.header_read_timeout_ms.max(1)),
                request_timeout: Duration::from_millis(settings.request_timeout_ms.max(1)),
                shutdown_grace: Duration::from_millis(settings.shutdown_grace_ms),
            },
        })
    }

    pub fn local_addr(&self) -> std::io::Result<std::net::SocketAddr> {
        self.listener.local_addr()
    }

    /// Where clients reach it: `https://` when it serves TLS.
    pub fn base_url(&self) -> std::io::Result<String> {
        let scheme = if self.tls.is_some() { "https" } else { "http" };
        Ok(format!("{scheme}://{}", self.local_addr()?))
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
        let lab = self.app.lab.clone();
        let hub = self.app.hub.clone();
        // Event streams end when the shutdown begins (each sends what the log holds first).
        let stopping = lab.clone();
        let shutdown = async move {
            shutdown.await;
            stopping.begin_stop();
            hub.close();
        };
        let router = api::router(self.app, self.limits.request_timeout);
        let served =
            serve_connections(self.listener, self.tls, router, self.limits, shutdown).await;
        // Running scans end at their next commit; the next start resumes them from it.
        let idle = lab.stop(self.limits.shutdown_grace).await;
        if !idle {
            tracing::warn!(grace = ?self.limits.shutdown_grace, "a run did not reach its checkpoint in time; the next start resumes it from the last one");
        }
        let _ = stop.send(true);
        for t in tasks {
            // A job in progress is left to its lease: another worker redoes it.
            t.abort();
        }
        served
    }
}

/// A client's byte stream, plain TCP or TLS over it.
trait Connection: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin + Send {}
impl<T: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin + Send> Connection for T {}

/// Accepts connections until `shutdown`, each served by hyper with a header read timeout; then
/// waits, at most the grace, for the open ones to finish (an event stream ends with it).
async fn serve_connections(
    listener: tokio::net::TcpListener,
    tls: Option<crate::tls::Tls>,
    router: axum::Router,
    limits: Limits,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
    use tower::ServiceExt;
    let mut builder = hyper_util::server::conn::auto::Builder::new(TokioExecutor::new());
    builder
        .http1()
        .timer(TokioTimer::new())
        .header_read_timeout(limits.header_read_timeout);
    let graceful = hyper_util::server::graceful::GracefulShutdown::new();
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        let (stream, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) => {
                    // Out of file descriptors and the like: wait a little, keep serving.
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
            () = &mut shutdown => break,
        };
        let service = hyper_util::service::TowerToHyperService::new(router.clone().map_request(
            |req: axum::http::Request<hyper::body::Incoming>| req.map(axum::body::Body::new),
        ));
        let builder = builder.clone();
        let watcher = graceful.watcher();
        let tls = tls.clone();
        tokio::spawn(async move {
            let stream: Box<dyn Connection> = match tls {
                None => Box::new(stream),
                Some(crate::tls::Tls(acceptor)) => {
                    // The handshake is bounded like the headers that follow it.
                    match tokio::time::timeout(limits.header_read_timeout, acceptor.accept(stream))
                        .await
                    {
                        Ok(Ok(s)) => Box::new(s),
                        Ok(Err(e)) => {
                            tracing::debug!(%peer, error = %e, "TLS handshake failed");
                            return;
                        }
                        Err(_) => {
                            tracing::debug!(%peer, "TLS handshake timed out");
                            return;
                        }
                    }
                }
            };
            let conn = builder.serve_connection_with_upgrades(TokioIo::new(stream), service);
            let served = watcher.watch(conn.into_owned()).await;
            if let Err(e) = served {
                tracing::debug!(%peer, error = %e, "connection ended");
            }
        });
    }
    drop(listener);
    if tokio::time::timeout(limits.shutdown_grace, graceful.shutdown())
        .await
        .is_err()
    {
        tracing::info!("connections still open at the end of the grace period are dropped");
    }
    Ok(())
}
