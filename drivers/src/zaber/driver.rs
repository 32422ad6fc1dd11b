//! Async Zaber ASCII driver: message ids and checksums on every command, so a late reply to an
//! earlier request is recognised and skipped; alerts and info lines are skipped; rejections and
//! fault warnings are typed faults; moves are followed by polling until IDLE under a deadline.

use std::sync::Arc;
use std::time::Duration;

use tokio::sync::Mutex;

use super::codec::{self, Command, Kind, Reply};
use crate::exchange::{ExchangeTiming, Link, ReplyError, Verdict, line_end};
use crate::fault::{DeviceCode, DeviceFault, DeviceName, FrameError};
use crate::transport::Transport;

/// About 100 ms per reply on the chain.
pub const DEFAULT_TIMING: ExchangeTiming = ExchangeTiming::new(Duration::from_millis(200));

/// One serial chain of Zaber devices.
#[derive(Debug)]
pub struct Zaber<T> {
    link: Link<T>,
    next_id: u8,
    pub poll_interval: Duration,
    pub move_timeout: Duration,
}

impl<T: Transport> Zaber<T> {
    pub fn new(transport: T, name: &str, timing: ExchangeTiming) -> Self {
        Zaber {
            link: Link::new(transport, DeviceName(format!("Zaber {name}")), timing),
            next_id: 0,
            poll_interval: Duration::from_millis(20),
            move_timeout: Duration::from_secs(60),
        }
    }

    pub fn transport(&self) -> &T {
        self.link.transport()
    }

    pub fn into_transport(self) -> T {
        self.link.into_transport()
    }

    /// Sends `text` to one axis with a fresh message id and a checksum; returns the matching reply.
    #[tracing::instrument(skip(self), fields(device = %self.link.device()), err)]
    pub async fn command(
        &mut self,
        device: u8,
        axis: u8,
        text: &str,
    ) -> Result<Reply, DeviceFault> {
        let id = self.next_id;
        self.next_id = (self.next_id + 1) % 100;
        let cmd = Command {
            device,
            axis,
            id: Some(id),
            text: text.to_owned(),
            checksum: true,
        };
        let request = codec::encode(&cmd);
        self.link
            .transact(
                &request,
                cmd.is_idempotent(),
                line_end(codec::REPLY_END),
                |line| {
                    let r = codec::decode(line)?;
                    if r.kind != Kind::Reply || r.id != Some(id) || r.device != device {
                        return Ok(Verdict::Skip);
                    }
                    if !r.accepted {
                        return Err(ReplyError::Device(codec::rejection(&r)));
                    }
                    if codec::is_fault_warning(&r.warning) {
                        return Err(ReplyError::Device(DeviceCode {
                            code: r.warning.clone(),
                            meaning: codec::warning_meaning(&r.warning),
                        }));
                    }
                    Ok(Verdict::Done(r))
                },
            )
            .await
    }

    pub async fn position_steps(&mut self, device: u8, axis: u8) -> Result<i64, DeviceFault> {
        let r = self.command(device, axis, "get pos").await?;
        r.data.trim().parse().map_err(|_| DeviceFault::Protocol {
            device: self.link.device().clone(),
            command: "get pos".into(),
            raw: r.data.clone(),
            source: FrameError::field("position", "an integer", r.data.clone()),
        })
    }

    pub async fn home(&mut self, device: u8, axis: u8) -> Result<(), DeviceFault> {
        self.command(device, axis, "home").await?;
        self.wait_idle(device, axis).await
    }

    pub async fn move_abs(&mut self, device: u8, axis: u8, steps: i64) -> Result<(), DeviceFault> {
        self.command(device, axis, &format!("move abs {steps}"))
            .await
            .map(|_| ())
    }

    /// Never repeated on a lost reply: the position is queried instead, by the caller.
    pub async fn move_rel(&mut self, device: u8, axis: u8, steps: i64) -> Result<(), DeviceFault> {
        self.command(device, axis, &format!("move rel {steps}"))
            .await
            .map(|_| ())
    }

    /// Whether the axis is moving, and its warning flag.
    pub async fn poll(&mut self, device: u8, axis: u8) -> Result<(bool, String), DeviceFault> {
        let r = self.command(device, axis, "").await?;
        Ok((r.busy, r.warning))
    }

    /// Polls until IDLE; a fault warning or the move deadline ends the wait with a fault.
    pub async fn wait_idle(&mut self, device: u8, axis: u8) -> Result<(), DeviceFault> {
        let deadline = tokio::time::Instant::now() + self.move_timeout;
        loop {
            let (busy, _) = self.poll(device, axis).await?;
            if !busy {
                return Ok(());
            }
            if tokio::time::Instant::now() >= deadline {
                return Err(DeviceFault::Timeout {
                    device: self.link.device().clone(),
                    command: format!("/{device} {axis} (until IDLE)"),
                    waited: self.move_timeout,
                });
            }
            tokio::time::sleep(self.poll_interval).await;
        }
    }
}

/// One Zaber axis in physical units, sharing its chain with the other axes.
#[derive(Debug)]
pub struct ZaberAxis<T> {
    pub bus: Arc<Mutex<Zaber<T>>>,
    pub device: u8,
    pub axis: u8,
    /// Microsteps per unit (degree, millimetre).
    pub steps_per_unit: f64,
    pub min: f64,
    pub max: f64,
}

impl<T: Transport> ZaberAxis<T> {
    fn steps(&self, value: f64) -> Result<i64, DeviceFault> {
        if !(self.min..=self.max).contains(&value) || !value.is_finite() {
            return Err(DeviceFault::Limit {
                device: DeviceName(format!("Zaber {}/{}", self.device, self.axis)),
                what: "target",
                value,
                lo: self.min,
                hi: self.max,
            });
        }
        Ok((value * self.steps_per_unit).round() as i64)
    }

    pub async fn start_move(&self, value: f64) -> Result<(), DeviceFault> {
        let steps = self.steps(value)?;
        self.bus
            .lock()
            .await
            .move_abs(self.device, self.axis, steps)
            .await
    }

    pub async fn wait(&self) -> Result<(), DeviceFault> {
        let mut bus = self.bus.lock().await;
        let deadline = tokio::time::Instant::now() + bus.move_timeout;
        loop {
            let (busy, _) = bus.poll(self.device, self.axis).await?;
            if !busy {
                return Ok(());
            }
            if tokio::time::Instant::now() >= deadline {
                return Err(DeviceFault::Timeout {
                    device: bus.link.device().clone(),
                    command: "poll until IDLE".into(),
                    waited: bus.move_timeout,
                });
            }
            let pause = bus.poll_interval;
            drop(bus);
            tokio::time::sleep(pause).await;
            bus = self.bus.lock().await;
        }
    }

    pub async fn position(&self) -> Result<f64, DeviceFault> {
        let steps = self
            .bus
            .lock()
            .await
            .position_steps(self.device, self.axis)
            .await?;
        Ok(steps as f64 / self.steps_per_unit)
    }

    pub async fn home(&self) -> Result<(), DeviceFault> {
        self.bus.lock().await.home(self.device, self.axis).await
    }
}
