//! The lab's instruments as the service runs them: their configuration (from gonio.toml), one
//! actor task per instrument that owns its ports, and the [`Lab`] handle the API and the
//! scheduler talk to. An instrument is a serial port and settings, or a `sim://` device: the
//! byte-exact simulators of gonio-sim on pseudo-terminals, reached through the same drivers.

pub mod actor;
pub mod connect;
#[cfg(feature = "sim")]
pub mod sim;
pub mod source;

use crate::events::EventHub;
use gonio_core::band::SpectralBand;
use gonio_drivers::gonio::kinematics::Kinematics;
use gonio_store::Store;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use tokio::sync::{Notify, mpsc, oneshot};

/// Move, settle and read, for time estimates when an instrument does not say.
pub const DEFAULT_SECONDS_PER_POINT: f64 = 0.5;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InstrumentKind {
    /// Motion axes, a photocurrent detector and a lamp monitor, run by the drivers' scan engine.
    Goniophotometer,
    /// A Konica Minolta LS-100/LS-110.
    LuminanceMeter,
    /// A Konica Minolta T-10A.
    IlluminanceMeter,
}

impl InstrumentKind {
    pub fn as_str(self) -> &'static str {
        match self {
            InstrumentKind::Goniophotometer => "goniophotometer",
            InstrumentKind::LuminanceMeter => "luminance_meter",
            InstrumentKind::IlluminanceMeter => "illuminance_meter",
        }
    }
}

/// `[[instrument]]` in gonio.toml.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InstrumentConfig {
    pub id: String,
    pub kind: InstrumentKind,
    /// A serial port path (`/dev/serial/by-id/...`) or `sim://` for a simulated device.
    pub port: String,
    #[serde(default)]
    pub settings: InstrumentSettings,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InstrumentSettings {
    /// Reply timeout of every exchange.
    pub reply_timeout_ms: u64,
    /// Retries of idempotent queries.
    pub retries: u32,
    /// For estimates: move, settle and read time of one point.
    pub seconds_per_point: Option<f64>,
    /// For adaptive scans: the detector's move, degrees, that takes as long as one reading's
    /// settle and read (the axes' speed times that time). The steering weighs each next exit's
    /// gain against the move to it; none: 10 degrees.
    pub travel_deg_per_reading: Option<f64>,
    /// sim:// only: the simulated clock runs this many times faster than the wall clock.
    pub sim_speed: f64,
    /// sim:// only: the seed of the simulated noise.
    pub sim_seed: u64,
    /// sim:// only: after this many points of a run, the detector stops answering long enough
    /// for the driver to give up (a device fault, for tests of fault handling).
    pub sim_fault_after_points: Option<u64>,
    /// sim:// only: the simulated detector's dark current (its offset without light), in A.
    pub sim_dark_current_a: f64,
    /// A goniophotometer on serial ports: `port` is its Zaber chain (devices 1-4: sample tilt,
    /// sample rotation, detector azimuth, detector elevation; 5: the sample slide), these are its
    /// P-9710 detector and its optional T-10A lamp monitor.
    pub detector_port: Option<String>,
    pub monitor_port: Option<String>,
    /// Zaber microsteps per degree (rotary axes) and per millimetre (the slide).
    pub steps_per_deg: f64,
    pub steps_per_mm: f64,
    /// Travel of the sample slide out of the beam; none: no slide (no automatic reference).
    pub slide_out_mm: Option<f64>,
    /// The detector's effective solid angle seen from the sample, for the BSDF normalisation,
    /// when no calibration scan measures it (`crate::calibration`).
    pub detector_solid_angle_sr: Option<f64>,
    /// A goniophotometer on serial ports: the band its detector head reads (`Visible` for a
    /// photopic head, `Solar` for a radiometric one). A plan of another band is refused until
    /// the head is changed and this set. A sim:// goniophotometer changes heads by itself.
    pub detector_band: SpectralBand,
}

impl Default for InstrumentSettings {
    fn default() -> Self {
        InstrumentSettings {
            reply_timeout_ms: 500,
            retries: 2,
            seconds_per_point: None,
            travel_deg_per_reading: None,
            sim_speed: 200.0,
            sim_seed: 1,
            sim_fault_after_points: None,
            sim_dark_current_a: 0.0,
            detector_port: None,
            monitor_port: None,
            steps_per_deg: 1000.0,
            steps_per_mm: 2000.0,
            slide_out_mm: Some(100.0),
            detector_solid_angle_sr: None,
            detector_band: SpectralBand::Visible,
        }
    }
}

impl InstrumentConfig {
    pub fn kinematics(&self) -> Kinematics {
        Kinematics::default()
    }

    pub fn seconds_per_point(&self) -> f64 {
        self.settings
            .seconds_per_point
            .unwrap_or(DEFAULT_SECONDS_PER_POINT)
    }

    /// What the steering of adaptive scans weighs a move by ([`InstrumentSettings`]).
    pub fn travel_deg_per_reading(&self) -> f64 {
        self.settings
            .travel_deg_per_reading
            .unwrap_or(gonio_core::fit::adaptive::DEFAULT_TRAVEL_DEG_PER_READING)
    }

    pub fn is_simulated(&self) -> bool {
        self.port.starts_with("sim://")
    }

    /// Can the instrument's detector read `band` as it is set up?
    pub fn reads_band(&self, band: SpectralBand) -> bool {
        self.is_simulated() || self.settings.detector_band == band
    }
}

#[derive(Debug, thiserror::Error)]
pub enum LabError {
    #[error("no instrument {0:?} is configured")]
    Unknown(String),
    #[error("instrument {0} is running a scan")]
    Busy(String),
    #[error("instrument {id}: {detail}")]
    Fault { id: String, detail: String },
    #[error("instrument {0} is not running")]
    Gone(String),
}

/// What an actor is asked (a few messages per scan).
#[derive(Debug)]
#[allow(clippy::large_enum_variant)]
pub enum ActorCommand {
    Run(gonio_store::Claim),
    Home(oneshot::Sender<Result<(), String>>),
}

#[derive(Debug)]
struct Handle {
    config: InstrumentConfig,
    tx: mpsc::Sender<ActorCommand>,
    busy: Arc<AtomicBool>,
}

#[derive(Debug)]
struct LabInner {
    instruments: BTreeMap<String, Handle>,
    wake: Arc<Notify>,
    /// The service is stopping: runs end at their next commit, and none starts.
    stopping: Arc<AtomicBool>,
}

/// The running instruments. Cheap to clone.
#[derive(Debug, Clone)]
pub struct Lab {
    inner: Arc<LabInner>,
}

impl Lab {
    /// Starts one actor per instrument (each opens its ports, or starts its simulator).
    /// Instruments are recorded in the store. The scheduler that hands them queued scans is
    /// started beside it ([`crate::scheduler::run`]).
    pub async fn start(
        store: Store,
        hub: EventHub,
        configs: Vec<InstrumentConfig>,
    ) -> Result<Lab, gonio_store::StoreError> {
        let wake = Arc::new(Notify::new());
        let stopping = Arc::new(AtomicBool::new(false));
        let mut instruments = BTreeMap::new();
        for config in configs {
            let settings = serde_json::to_value(&config.settings).unwrap_or_default();
            store
                .upsert_instrument(&config.id, config.kind.as_str(), &config.port, &settings)
                .await?;
            let (tx, rx) = mpsc::channel(8);
            let busy = Arc::new(AtomicBool::new(false));
            tokio::spawn(actor::run(
                config.clone(),
                store.clone(),
                hub.clone(),
                rx,
                Arc::clone(&busy),
                Arc::clone(&wake),
                Arc::clone(&stopping),
            ));
            instruments.insert(config.id.clone(), Handle { config, tx, busy });
        }
        Ok(Lab {
            inner: Arc::new(LabInner {
                instruments,
                wake,
                stopping,
            }),
        })
    }

    /// A lab with no instruments (for tests of the API alone).
    pub fn empty() -> Lab {
        Lab {
            inner: Arc::new(LabInner {
                instruments: BTreeMap::new(),
                wake: Arc::new(Notify::new()),
                stopping: Arc::new(AtomicBool::new(false)),
            }),
        }
    }

    pub fn instrument(&self, id: &str) -> Option<InstrumentConfig> {
        self.inner.instruments.get(id).map(|h| h.config.clone())
    }

    pub fn ids(&self) -> Vec<String> {
        self.inner.instruments.keys().cloned().collect()
    }

    /// Something changed in the queue: the scheduler looks now.
    pub fn wake(&self) {
        self.inner.wake.notify_one();
    }

    pub(crate) fn wake_handle(&self) -> Arc<Notify> {
        Arc::clone(&self.inner.wake)
    }

    /// A control was requested for a scan on this instrument (honoured at the next checkpoint).
    pub fn control(&self, _instrument: &str) {
        self.wake();
    }

    /// Stops the lab: no run starts any more, a running one ends at its next commit (its scan
    /// stays `running` in the store, and the next start resumes it from that checkpoint) and
    /// its instrument goes to its safe state. True when every actor was idle within `grace`.
    pub async fn stop(&self, grace: std::time::Duration) -> bool {
        self.begin_stop();
        let deadline = tokio::time::Instant::now() + grace;
        loop {
            let busy = self
                .inner
                .instruments
                .values()
                .any(|h| h.busy.load(Ordering::SeqCst));
            if !busy {
                return true;
            }
            if tokio::time::Instant::now() >= deadline {
                return false;
            }
            tokio::time::sleep(std::time::Duration::from_millis(20)).await;
        }
    }

    /// No run starts from now on, and running ones end at their next commit.
    pub fn begin_stop(&self) {
        self.inner.stopping.store(true, Ordering::SeqCst);
    }

    pub fn is_stopping(&self) -> bool {
        self.inner.stopping.load(Ordering::SeqCst)
    }

    pub fn is_busy(&self, id: &str) -> bool {
        self.inner
            .instruments
            .get(id)
            .is_some_and(|h| h.busy.load(Ordering::SeqCst))
    }

    /// Hands a claimed scan to its instrument's actor; false if the actor is gone.
    pub(crate) async fn dispatch(&self, claim: gonio_store::Claim) -> bool {
        let Some(h) = self.inner.instruments.get(&claim.scan.instrument_id) else {
            return false;
        };
        h.busy.store(true, Ordering::SeqCst);
        if h.tx.send(ActorCommand::Run(claim)).await.is_err() {
            h.busy.store(false, Ordering::SeqCst);
            return false;
        }
        true
    }

    pub async fn home(&self, id: &str) -> Result<(), LabError> {
        let h = self
            .inner
            .instruments
            .get(id)
            .ok_or_else(|| LabError::Unknown(id.to_string()))?;
        if h.busy.swap(true, Ordering::SeqCst) {
            return Err(LabError::Busy(id.to_string()));
        }
        let (tx, rx) = oneshot::channel();
        let sent = h.tx.send(ActorCommand::Home(tx)).await;
        let out = match sent {
            Err(_) => Err(LabError::Gone(id.to_string())),
            Ok(()) => match rx.await {
                Ok(Ok(())) => Ok(()),
                Ok(Err(detail)) => Err(LabError::Fault {
                    id: id.to_string(),
                    detail,
                }),
                Err(_) => Err(LabError::Gone(id.to_string())),
            },
        };
        h.busy.store(false, Ordering::SeqCst);
        self.wake();
        out
    }
}
