//! `gonio.toml`: where the service listens, which database it uses, and the lab's instruments.
//! Read by the binary only; the library takes the resolved [`Settings`].
//!
//! ```toml
//! listen = "127.0.0.1:8570"
//! database = "sqlite://gonio.db"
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
}
