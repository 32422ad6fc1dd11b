//! Async T-10A driver. It owns the spec's timing rules: wait after PC-mode entry and after the hold
//! broadcast; after a change of conditions (range, CCF) the next reply still carries data measured
//! with the previous conditions, so it waits the settling time (3 s auto range, 1 s fixed) and
//! reads again; a value whose range differs from the previous reply's is stale (auto-range change)
//! and is read again a measurement period later. Over range, head power off, EEPROM errors and a
//! low battery are faults, never values.

use std::collections::HashMap;
use std::time::Duration;

use super::codec::{self, Conditions, HeadError, Range, Reading, Request};
use crate::exchange::{ExchangeTiming, Link, Verdict};
use crate::fault::{DeviceCode, DeviceFault, DeviceName};
use crate::transport::Transport;

/// The spec's waits; tests scale them down together with the simulator's clock.
#[derive(Debug, Clone, PartialEq)]
pub struct T10aTiming {
    pub exchange: ExchangeTiming,
    pub after_pc_mode: Duration,
    pub after_hold: Duration,
    /// The meter measures every 500 ms; polling faster re-reads the same value.
    pub measurement_period: Duration,
    pub settle_auto: Duration,
    pub settle_manual: Duration,
}

impl T10aTiming {
    pub const SPEC: T10aTiming = T10aTiming {
        exchange: ExchangeTiming::new(Duration::from_secs(1)),
        after_pc_mode: Duration::from_millis(500),
        after_hold: Duration::from_millis(500),
        measurement_period: Duration::from_millis(500),
        settle_auto: Duration::from_secs(3),
        settle_manual: Duration::from_secs(1),
    };

    /// Every wait divided by `factor` (for simulators running fast).
    pub fn scaled(&self, factor: f64) -> T10aTiming {
        let s = |d: Duration| d.div_f64(factor);
        T10aTiming {
            exchange: ExchangeTiming {
                reply_timeout: self.exchange.reply_timeout,
                ..self.exchange.clone()
            },
            after_pc_mode: s(self.after_pc_mode),
            after_hold: s(self.after_hold),
            measurement_period: s(self.measurement_period),
            settle_auto: s(self.settle_auto),
            settle_manual: s(self.settle_manual),
        }
    }
}

/// How often a read is repeated while the value is stale, before giving up.
const MAX_STALE_READS: usize = 4;

#[derive(Debug)]
pub struct T10a<T> {
    link: Link<T>,
    timing: T10aTiming,
    conditions: HashMap<u8, (bool, Range)>,
    last_range: HashMap<u8, Range>,
}

impl<T: Transport> T10a<T> {
    pub fn new(transport: T, name: &str, timing: T10aTiming) -> Self {
        T10a {
            link: Link::new(
                transport,
                DeviceName(format!("T-10A {name}")),
                timing.exchange.clone(),
            ),
            timing,
            conditions: HashMap::new(),
            last_range: HashMap::new(),
        }
    }

    pub fn transport(&self) -> &T {
        self.link.transport()
    }

    pub fn into_transport(self) -> T {
        self.link.into_transport()
    }

    /// Command 54, then the spec's 500 ms before anything else.
    #[tracing::instrument(skip(self), fields(device = %self.link.device()), err)]
    pub async fn enter_pc_mode(&mut self) -> Result<(), DeviceFault> {
        let req = codec::encode(&Request::PcMode);
        self.link
            .transact(&req, true, codec::frame_len, |bytes| {
                let (f, _) = codec::decode(bytes)?;
                Ok(if f.command == 54 {
                    Verdict::Done(())
                } else {
                    Verdict::Skip
                })
            })
            .await?;
        tokio::time::sleep(self.timing.after_pc_mode).await;
        Ok(())
    }

    /// Hold (or release) every head at once with the broadcast command 55; there is no reply.
    pub async fn hold_all(&mut self, hold: bool) -> Result<(), DeviceFault> {
        self.link
            .send_only(&codec::encode(&Request::HoldAll { hold }))
            .await?;
        tokio::time::sleep(self.timing.after_hold).await;
        Ok(())
    }

    async fn read_once(
        &mut self,
        head: u8,
        conditions: Conditions,
    ) -> Result<Reading, DeviceFault> {
        let req = codec::encode(&Request::Read { head, conditions });
        self.link
            .transact(&req, true, codec::frame_len, |bytes| {
                let (f, _) = codec::decode(bytes)?;
                if f.head != head || f.command != 10 {
                    return Ok(Verdict::Skip);
                }
                Ok(Verdict::Done(codec::decode_reading(&f)?))
            })
            .await
    }

    /// The illuminance of one head under `conditions`, only once it can be trusted.
    #[tracing::instrument(skip(self), fields(device = %self.link.device()), err)]
    pub async fn read(&mut self, head: u8, conditions: Conditions) -> Result<Reading, DeviceFault> {
        let command = format!("read head {head:02}");
        let key = (conditions.ccf, conditions.range);
        for _ in 0..MAX_STALE_READS {
            let reading = self.read_once(head, conditions).await?;
            if self.conditions.insert(head, key) != Some(key) {
                let settle = if conditions.range == Range::AUTO {
                    self.timing.settle_auto
                } else {
                    self.timing.settle_manual
                };
                tracing::debug!(
                    head,
                    ?settle,
                    "conditions changed: waiting before trusting data"
                );
                self.last_range.remove(&head);
                tokio::time::sleep(settle).await;
                continue;
            }
            let s = reading.status;
            let fault = |meaning| DeviceFault::Device {
                device: self.link.device().clone(),
                command: command.clone(),
                code: DeviceCode {
                    code: format!("head {head:02} status {:?}", s),
                    meaning,
                },
            };
            match s.error {
                HeadError::None => {}
                HeadError::OverRange => {
                    return Err(DeviceFault::OverRange {
                        device: self.link.device().clone(),
                        command,
                    });
                }
                HeadError::HeadPowerOff => return Err(fault("receptor head power off")),
                HeadError::Eeprom1 | HeadError::Eeprom2 => {
                    return Err(fault("EEPROM error: power-cycle the meter"));
                }
                HeadError::Other(_) => return Err(fault("undocumented error digit")),
            }
            if s.battery_low {
                return Err(fault("battery low: the value must not be used"));
            }
            if self
                .last_range
                .insert(head, s.range)
                .is_some_and(|r| r != s.range)
            {
                tracing::debug!(
                    head,
                    range = s.range.0,
                    "auto-range change: value is stale, reading again"
                );
                tokio::time::sleep(self.timing.measurement_period).await;
                continue;
            }
            if reading.illuminance_lx.is_none() {
                return Err(DeviceFault::Protocol {
                    device: self.link.device().clone(),
                    command,
                    raw: String::new(),
                    source: crate::FrameError::field("Ev", "a value", "an empty block"),
                });
            }
            return Ok(reading);
        }
        Err(DeviceFault::Device {
            device: self.link.device().clone(),
            command,
            code: DeviceCode {
                code: "unsettled".into(),
                meaning: "the range kept changing; no value could be trusted",
            },
        })
    }

    /// Illuminance in lux of one head, auto range, CCF off.
    pub async fn illuminance_lx(&mut self, head: u8) -> Result<f64, DeviceFault> {
        let r = self.read(head, Conditions::RUN_AUTO).await?;
        Ok(r.illuminance_lx.unwrap_or(f64::NAN))
    }

    /// Samples several heads at one instant: hold broadcast, read each, release.
    pub async fn read_simultaneous(&mut self, heads: &[u8]) -> Result<Vec<Reading>, DeviceFault> {
        self.hold_all(true).await?;
        let mut out = Vec::with_capacity(heads.len());
        let mut result = Ok(());
        for &h in heads {
            match self
                .read(
                    h,
                    Conditions {
                        hold: true,
                        ..Conditions::RUN_AUTO
                    },
                )
                .await
            {
                Ok(r) => out.push(r),
                Err(e) => {
                    result = Err(e);
                    break;
                }
            }
        }
        self.hold_all(false).await?;
        result.map(|()| out)
    }
}
