//! `gonio.toml`: where the service listens, which database it uses, and the lab's instruments.
//! Read by the binary only; the library takes the resolved [`Settings`].
//!
//! ```toml
//! listen = "127.0.0.1:8570"
//! database = "sqlite://gonio.db"
//! signing_key = "/etc/gonio/lab.key"   # certificates; none: certification is refused
//! workers = 1                          # in-process fit/generate workers
//! job_lease_ms = 30000
//! header_read_timeout_ms = 10000       # a client slower than this with its headers is dropped
//! request_timeout_ms = 60000           # a request (its body read and answer; not event streams)
//! shutdown_grace_ms = 30000            # on stop: running scans commit their chunk, connections end
//!
//! [tls]                                # optional: serve https (PEM files)
//! certificate = "/etc/gonio/tls/fullchain.pem"
//! key = "/etc/gonio/tls/key.pem"
//!
//! [[instrument]]
//! id = "gonio-1"
//! kind = "goniophotometer"
//! port = "sim://goniophotometer"
//! settings = { sim_speed = 500.0 }
//! ```

use crate::instruments::InstrumentConfig;
use serde::{Deserialize, Serialize};

#[derive(Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    #[serde(default = "default_listen")]
    pub listen: String,
    #[serde(default = "default_database")]
    pub database: String,
    #[serde(default, rename = "instrument")]
    pub instruments: Vec<InstrumentConfig>,
    /// The lab's Ed25519 secret key (`gonio key generate`); without it nothing is certified.
    #[serde(default)]
    pub signing_key: Option<String>,
    /// Fit and generate workers inside the service (0: only standalone `gonio worker`s).
    #[serde(default = "default_workers")]
    pub workers: usize,
    /// How long a job's claim lasts without a heartbeat.
    #[serde(default = "default_lease_ms")]
    pub job_lease_ms: u64,
    /// A connection that has not sent a request's headers in this time is closed.
    #[serde(default = "default_header_read_timeout_ms")]
    pub header_read_timeout_ms: u64,
    /// A request not answered in this time (a body sent too slowly, most often) gets 408; event
    /// streams are not bounded.
    #[serde(default = "default_request_timeout_ms")]
    pub request_timeout_ms: u64,
    /// On shutdown: how long running scans may take to commit the chunk they are in, and open
    /// connections to finish.
    #[serde(default = "default_shutdown_grace_ms")]
    pub shutdown_grace_ms: u64,
    /// Serve https with this certificate and key; none: plain http (behind a proxy that
    /// terminates TLS, or on loopback).
    #[serde(default)]
    pub tls: Option<crate::tls::TlsSettings>,
}

fn default_header_read_timeout_ms() -> u64 {
    10_000
}

fn default_request_timeout_ms() -> u64 {
    60_000
}

fn default_shutdown_grace_ms() -> u64 {
    30_000
}

fn default_workers() -> usize {
    1
}

fn default_lease_ms() -> u64 {
    30_000
}

impl std::fmt::Debug for Settings {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // A PostgreSQL URL may carry a password.
        let db = match self.database.split_once('@') {
            Some((_, host)) => format!("(credentials hidden)@{host}"),
            None => self.database.clone(),
        };
        f.debug_struct("Settings")
            .field("listen", &self.listen)
            .field("database", &db)
            .field("instruments", &self.instruments)
            .field("signing_key", &self.signing_key)
            .field("workers", &self.workers)
            .field("job_lease_ms", &self.job_lease_ms)
            .field("header_read_timeout_ms", &self.header_read_timeout_ms)
            .field("request_timeout_ms", &self.request_timeout_ms)
            .field("shutdown_grace_ms", &self.shutdown_grace_ms)
            .field("tls", &self.tls)
            .finish()
    }
}

fn default_listen() -> String {
    "127.0.0.1:8570".into()
}

fn default_database() -> String {
    "sqlite://gonio.db".into()
}

impl Default for Settings {
    /// The embedded defaults: SQLite next to the working directory and a simulated lab.
    fn default() -> Self {
        Settings {
            listen: default_listen(),
            database: default_database(),
            instruments: vec![
                InstrumentConfig {
                    id: "gonio-1".into(),
                    kind: crate::instruments::InstrumentKind::Goniophotometer,
                    port: "sim://goniophotometer".into(),
                    settings: Default::default(),
                },
                InstrumentConfig {
                    id: "ls100-1".into(),
                    kind: crate::instruments::InstrumentKind::LuminanceMeter,
                    port: "sim://ls100".into(),
                    settings: Default::default(),
                },
            ],
            signing_key: None,
            workers: default_workers(),
            job_lease_ms: default_lease_ms(),
            header_read_timeout_ms: default_header_read_timeout_ms(),
            request_timeout_ms: default_request_timeout_ms(),
            shutdown_grace_ms: default_shutdown_grace_ms(),
            tls: None,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: {source}")]
    Toml {
        path: String,
        #[source]
        source: toml::de::Error,
    },
    #[error("{path}: instrument id {id:?} appears twice")]
    DuplicateInstrument { path: String, id: String },
    #[error(
        "{path}: instrument {id:?}: travel_deg_per_reading = {value}: expected degrees above 0"
    )]
    BadTravel {
        path: String,
        id: String,
        value: f64,
    },
}

impl Settings {
    pub fn from_toml(text: &str, path: &str) -> Result<Settings, ConfigError> {
        let s: Settings = toml::from_str(text).map_err(|source| ConfigError::Toml {
            path: path.into(),
            source,
        })?;
        let mut ids: Vec<&str> = s.instruments.iter().map(|i| i.id.as_str()).collect();
        ids.sort();
        if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
            return Err(ConfigError::DuplicateInstrument {
                path: path.into(),
                id: w[0].into(),
            });
        }
        // The steering divides each move by it.
        if let Some((id, value)) = s.instruments.iter().find_map(|i| {
            let t = i.settings.travel_deg_per_reading?;
            (!(t.is_finite() && t > 0.0)).then(|| (i.id.clone(), t))
        }) {
            return Err(ConfigError::BadTravel {
                path: path.into(),
                id,
                value,
            });
        }
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_documented_example_parses_and_unknown_keys_are_refused() {
        let s = Settings::from_toml(
            "listen = \"127.0.0.1:1\"\ndatabase = \"sqlite://x.db\"\n[[instrument]]\nid = \"g\"\nkind = \"goniophotometer\"\nport = \"sim://goniophotometer\"\nsettings = { sim_speed = 500.0 }\n",
            "gonio.toml",
        )
        .unwrap();
        assert_eq!(s.instruments[0].settings.sim_speed, 500.0);
        assert!(Settings::from_toml("lisen = \"x\"", "gonio.toml").is_err());
    }

    #[test]
    fn the_deployed_example_parses_with_each_goniophotometers_travel() {
        use crate::instruments::InstrumentKind;
        let s = Settings::from_toml(
            include_str!("../../../deploy/gonio.toml"),
            "deploy/gonio.toml",
        )
        .unwrap();
        let travel: Vec<f64> = s
            .instruments
            .iter()
            .filter(|i| i.kind == InstrumentKind::Goniophotometer)
            .map(|i| i.travel_deg_per_reading())
            .collect();
        let zero = "[[instrument]]\nid = \"g\"\nkind = \"goniophotometer\"\nport = \"sim://goniophotometer\"\nsettings = { travel_deg_per_reading = 0.0 }\n";
        assert_eq!(
            Settings::from_toml(zero, "gonio.toml")
                .unwrap_err()
                .to_string(),
            "gonio.toml: instrument \"g\": travel_deg_per_reading = 0: expected degrees above 0"
        );
        // The simulated one states none (the virtual lab's 10 degrees); the lab's its own.
        assert_eq!(
            travel,
            [
                gonio_core::fit::adaptive::DEFAULT_TRAVEL_DEG_PER_READING,
                15.0
            ]
        );
    }
}
