//! `sim://` instruments (the `sim` feature): gonio-sim's byte-exact simulators on
//! pseudo-terminals, driven through the same drivers as the real ports. The simulated
//! goniophotometer reads the virtual roller-shade fabric in the band each plan names (its
//! detector head is swapped by itself); a test may ask it for a detector fault after so many
//! points (`sim_fault_after_points`).

use super::source::{
    Device, EngineSource, PointHook, Simulators, SourceFault, illuminance_meter, luminance_meter,
};
use super::{InstrumentConfig, InstrumentKind};
use crate::calibration::KnownDetector;
use gonio_drivers::exchange::ExchangeTiming;
use gonio_sim::lab::{Lab as SimLab, LabConfig, connect_goniophotometer};
use gonio_sim::{Fault, SimClock, SimPort};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

/// The simulated lab behind a sim:// goniophotometer's ports (dropping it closes them), and the
/// detector fault it is asked for, if any.
#[derive(Debug)]
pub struct SimHarness {
    pub lab: SimLab,
    pub fault: Option<InjectedFault>,
}

/// A detector fault the simulated lab is asked for once the source has taken `after_points`
/// points: the detector ignores enough requests for the driver to give up.
#[derive(Debug)]
pub struct InjectedFault {
    pub after_points: u64,
    pub taken: u64,
    pub replies_dropped: usize,
    pub fired: bool,
}

impl PointHook for SimHarness {
    fn detector_band(&mut self, band: gonio_core::band::SpectralBand) {
        self.lab.scene.set_band(band);
    }

    fn mount_standard(&mut self, reflectance: Option<f64>) {
        self.lab.scene.mount(reflectance.map(|r| {
            Arc::new(gonio_sim::virtual_sample::GlossyReflector::diffuse_standard(r))
                as Arc<dyn gonio_sim::virtual_sample::AnalyticBsdf>
        }));
    }

    fn known_calibration(&self) -> Option<KnownDetector> {
        let c = &self.lab.config;
        // The lab's P-9710 reads its dark current on the range that holds it, in steps of that
        // range's resolution: a reading of nothing carries that rounding too.
        use gonio_drivers::p9710::codec;
        let step = codec::range_holding(c.dark_current_a).map_or(0.0, |r| {
            codec::range_full_scale_a(r) / codec::COUNTS_PER_RANGE
        });
        Some(KnownDetector {
            solid_angle_sr: c.detector_solid_angle_sr(),
            dark_current_a: c.dark_current_a,
            dark_noise_a: c.noise_floor_a.hypot(step / 12f64.sqrt()),
            noise_relative: c.noise_relative,
            beam_current_a: c.beam_current_a,
        })
    }

    /// Counts a point the scan took, and fires the injected fault when its time has come.
    fn point_taken(&mut self) {
        let Some(f) = self.fault.as_mut() else {
            return;
        };
        f.taken += 1;
        if !f.fired && f.taken >= f.after_points {
            f.fired = true;
            for _ in 0..f.replies_dropped {
                self.lab.detector.inject(Fault::NoReply);
            }
        }
    }
}

fn sim_dir(cfg: &InstrumentConfig) -> PathBuf {
    std::env::temp_dir().join(format!("gonio-sim-{}-{}", std::process::id(), cfg.id))
}

/// Starts the simulator of a sim:// instrument and connects to it through the drivers.
pub async fn connect(
    cfg: &InstrumentConfig,
    t: ExchangeTiming,
) -> Result<(Device, Simulators), SourceFault> {
    let speed = cfg.settings.sim_speed;
    match cfg.kind {
        InstrumentKind::Goniophotometer => {
            let config = LabConfig {
                speed,
                seed: cfg.settings.sim_seed,
                dark_current_a: cfg.settings.sim_dark_current_a,
                ..LabConfig::default()
            };
            let sample = Arc::new(gonio_sim::virtual_sample::RollerShadeFabric::lab_default());
            let lab = SimLab::start(&sim_dir(cfg), config, sample)
                .await
                .map_err(|e| SourceFault::Open(format!("simulated lab: {e}")))?;
            let gonio = connect_goniophotometer(&lab, t.clone()).await?;
            let fault = cfg.settings.sim_fault_after_points.map(|n| InjectedFault {
                after_points: n,
                taken: 0,
                replies_dropped: t.retries as usize + 1,
                fired: false,
            });
            Ok((
                Device::Gonio(Box::new(EngineSource {
                    gonio,
                    hook: Some(Box::new(SimHarness { lab, fault })),
                    travel_deg_per_reading: cfg.travel_deg_per_reading(),
                    noise_relative: None,
                })),
                Simulators { port: None },
            ))
        }
        InstrumentKind::LuminanceMeter => {
            let port = SimPort::spawn(
                gonio_sim::ls100::Ls100Sim::new(Box::new(|t: Duration| {
                    15_000.0 * (1.0 + 0.01 * (t.as_secs_f64() / 60.0).sin())
                })),
                SimClock::new(speed),
                sim_dir(cfg).with_extension("ls100"),
            )
            .await
            .map_err(|e| SourceFault::Open(format!("simulated LS-100: {e}")))?;
            let m = luminance_meter(port.path(), cfg, t).await?;
            Ok((
                Device::Luminance(m),
                Simulators {
                    port: Some(Arc::new(port)),
                },
            ))
        }
        InstrumentKind::IlluminanceMeter => {
            let port = SimPort::spawn(
                gonio_sim::t10a::T10aSim::new(
                    &[0],
                    Box::new(|_, t: Duration| 1200.0 + 5.0 * (t.as_secs_f64() / 30.0).sin()),
                ),
                SimClock::new(speed),
                sim_dir(cfg).with_extension("t10a"),
            )
            .await
            .map_err(|e| SourceFault::Open(format!("simulated T-10A: {e}")))?;
            let m = illuminance_meter(port.path(), cfg, t, speed).await?;
            Ok((
                Device::Illuminance(m),
                Simulators {
                    port: Some(Arc::new(port)),
                },
            ))
        }
    }
}
