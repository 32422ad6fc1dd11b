//! Which way an instrument is reached: its serial ports, or (`sim://`, with the `sim` feature)
//! a simulator started for it.

use super::InstrumentConfig;
use super::source::{self, Device, Simulators, SourceFault, timing};

/// Opens an instrument's ports (starting its simulator for sim://) and brings it to remote mode.
pub async fn connect(cfg: &InstrumentConfig) -> Result<(Device, Simulators), SourceFault> {
    let t = timing(cfg);
    if cfg.is_simulated() {
        #[cfg(feature = "sim")]
        return super::sim::connect(cfg, t).await;
        #[cfg(not(feature = "sim"))]
        return Err(SourceFault::Open(format!(
            "{}: {} is a simulated instrument, and this build has no simulators (the `sim` feature)",
            cfg.id, cfg.port
        )));
    }
    source::connect_serial(cfg, t).await
}
