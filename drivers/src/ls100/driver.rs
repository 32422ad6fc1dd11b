//! Async LS-100 / LS-110 driver: one command in flight, input flushed before each, reads repeated
//! after a lost or damaged reply, `ER10`/`ER19` reported as over range, and a meter that stopped
//! answering told apart from a slow one by a `DSR` probe (the "sulking" meter that dropped out of
//! remote mode, reference/instruments.md 1.1).

use std::time::Duration;

use super::codec::{self, Command, Measurement, Mode, Reply, Value};
use crate::exchange::{ExchangeTiming, Link, ReplyError, Verdict, line_end};
use crate::fault::{DeviceFault, DeviceName, FrameError};
use crate::transport::Transport;

/// The manual: a reply not taken within 5 s is dropped by the meter; SLOW mode measures ~400 ms.
pub const DEFAULT_TIMING: ExchangeTiming = ExchangeTiming::new(Duration::from_secs(5));

#[derive(Debug)]
pub struct Ls100<T> {
    link: Link<T>,
}

impl<T: Transport> Ls100<T> {
    pub fn new(transport: T, name: &str, timing: ExchangeTiming) -> Self {
        Ls100 {
            link: Link::new(transport, DeviceName(format!("LS-100 {name}")), timing),
        }
    }

    pub fn transport(&self) -> &T {
        self.link.transport()
    }

    pub fn into_transport(self) -> T {
        self.link.into_transport()
    }

    /// Sends one command and decodes its reply.
    #[tracing::instrument(skip(self), fields(device = %self.link.device()), err)]
    pub async fn command(&mut self, cmd: &Command) -> Result<Reply, DeviceFault> {
        let request = codec::encode(cmd);
        let kind = cmd.reply_kind();
        let result = self
            .link
            .transact(
                &request,
                cmd.is_idempotent(),
                line_end(codec::TERMINATOR),
                |line| match codec::decode(line, kind) {
                    Ok(r) => Ok(Verdict::Done(r)),
                    Err(Ok(e)) if e.is_over_range() => Err(ReplyError::OverRange),
                    Err(Ok(e)) => Err(ReplyError::Device(e.code())),
                    Err(Err(f)) => Err(ReplyError::Frame(f)),
                },
            )
            .await;
        match result {
            Err(DeviceFault::Timeout { .. }) if !matches!(cmd, Command::ReadDisplayed) => {
                Err(self.probe_remote(&request).await)
            }
            other => other,
        }
    }

    /// After a silent meter: a `DSR` that is answered means the meter is slow; one that is not
    /// means it is no longer in remote mode (power-cycle with F held is the only cure).
    async fn probe_remote(&mut self, request: &[u8]) -> DeviceFault {
        let command = String::from_utf8_lossy(request).trim_end().to_owned();
        let probe = codec::encode(&Command::ReadDisplayed);
        let answered = self
            .link
            .transact(&probe, false, line_end(codec::TERMINATOR), |_| {
                Ok::<_, ReplyError>(Verdict::Done(()))
            })
            .await;
        match answered {
            Ok(()) => DeviceFault::Timeout {
                device: self.link.device().clone(),
                command,
                waited: self.link.timing.reply_timeout,
            },
            Err(DeviceFault::Timeout { .. }) => DeviceFault::NotRemote {
                device: self.link.device().clone(),
                command,
            },
            Err(other) => other,
        }
    }

    /// Puts the meter in a mode; `MDS,04` (absolute) is the usual first command after connecting.
    pub async fn set_mode(&mut self, mode: Mode) -> Result<(), DeviceFault> {
        self.expect_ok(&Command::SetMode(mode)).await
    }

    pub async fn measure(&mut self) -> Result<Measurement, DeviceFault> {
        self.expect_measurement(&Command::Measure).await
    }

    pub async fn read_displayed(&mut self) -> Result<Measurement, DeviceFault> {
        self.expect_measurement(&Command::ReadDisplayed).await
    }

    /// Measures and returns the luminance in cd/m^2 (a meter in % mode is a protocol fault here).
    pub async fn measure_luminance_cd_m2(&mut self) -> Result<f64, DeviceFault> {
        let m = self.measure().await?;
        match m.value {
            Value::Luminance {
                luminance_cd_m2, ..
            } => Ok(luminance_cd_m2),
            Value::Relative { .. } => {
                Err(self.unexpected("MES", "a luminance, the meter is in % mode"))
            }
        }
    }

    pub async fn clear(&mut self) -> Result<(), DeviceFault> {
        self.expect_ok(&Command::Clear).await
    }

    pub async fn store_reference(&mut self) -> Result<(), DeviceFault> {
        self.expect_ok(&Command::StoreReference).await
    }

    pub async fn write_reference(&mut self, v: f64) -> Result<(), DeviceFault> {
        self.expect_ok(&Command::WriteReference(v)).await
    }

    /// The 100 % reference: unit character (`c` or `f`) and value.
    pub async fn read_reference(&mut self) -> Result<(char, f64), DeviceFault> {
        match self.command(&Command::ReadReference).await? {
            Reply::UnitValue { unit, value, .. } => Ok((unit, value)),
            _ => Err(self.unexpected("CMR", "unit and value")),
        }
    }

    pub async fn read_user_calibration(&mut self) -> Result<(char, f64), DeviceFault> {
        match self.command(&Command::ReadUserCalibration).await? {
            Reply::UnitValue { unit, value, .. } => Ok((unit, value)),
            _ => Err(self.unexpected("LMR", "unit and value")),
        }
    }

    pub async fn write_user_calibration(&mut self, v: f64) -> Result<(), DeviceFault> {
        self.expect_ok(&Command::WriteUserCalibration(v)).await
    }

    pub async fn read_ccf(&mut self) -> Result<f64, DeviceFault> {
        match self.command(&Command::ReadCcf).await? {
            Reply::Value { value, .. } => Ok(value),
            _ => Err(self.unexpected("CCR", "a factor")),
        }
    }

    pub async fn write_ccf(&mut self, v: f64) -> Result<(), DeviceFault> {
        self.expect_ok(&Command::WriteCcf(v)).await
    }

    async fn expect_ok(&mut self, cmd: &Command) -> Result<(), DeviceFault> {
        self.command(cmd).await.map(|_| ())
    }

    async fn expect_measurement(&mut self, cmd: &Command) -> Result<Measurement, DeviceFault> {
        match self.command(cmd).await? {
            Reply::Measurement(m) => Ok(m),
            _ => Err(self.unexpected("MES", "a measurement")),
        }
    }

    fn unexpected(&self, command: &str, expected: &'static str) -> DeviceFault {
        DeviceFault::Protocol {
            device: self.link.device().clone(),
            command: command.into(),
            raw: String::new(),
            source: FrameError::field("reply", expected, "another kind of reply"),
        }
    }
}
