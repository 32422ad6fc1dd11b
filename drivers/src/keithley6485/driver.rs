//! Async Keithley 6485 driver: setting commands are checked through the error queue after each
//! group; `READ?` is an idempotent query (repeated after a lost reply); overflow is a typed fault.
//! Before a command after a timeout the input is flushed, as for every device.

use std::time::Duration;

use super::codec::{self, Command, Reading};
use crate::exchange::{ExchangeTiming, Link, ReplyError, Verdict, line_end};
use crate::fault::{DeviceFault, DeviceName};
use crate::photocurrent::CurrentReading;
use crate::transport::Transport;

/// NPLC 1 at 50 Hz is 20 ms; autorange may search several ranges.
pub const DEFAULT_TIMING: ExchangeTiming = ExchangeTiming::new(Duration::from_millis(1500));

#[derive(Debug)]
pub struct Keithley6485<T> {
    link: Link<T>,
    /// What the driver's own commands left the meter's range at: the meter does not say which
    /// range a reading was taken on, and its resolution depends on it.
    range: RangeState,
}

/// The range the meter reads on, as far as this driver has set it.
#[derive(Debug, Clone, Copy, PartialEq)]
enum RangeState {
    /// Not set since the driver connected, since `*RST`, or since a command that may not have
    /// been taken.
    Unknown,
    /// `CURR:RANG`: this full scale.
    Fixed(f64),
    /// Autorange: a reading is on the most sensitive range that holds it.
    Auto,
}

impl RangeState {
    fn moved_by(cmd: &Command) -> bool {
        matches!(
            cmd,
            Command::Reset | Command::Range(_) | Command::AutoRange(_)
        )
    }

    fn after(self, cmd: &Command) -> RangeState {
        match (cmd, self) {
            (Command::Reset, _) => RangeState::Unknown,
            (Command::Range(v), _) => RangeState::Fixed(codec::range_set_by(*v)),
            (Command::AutoRange(true), _) => RangeState::Auto,
            // Autorange off keeps whichever range it was on.
            (Command::AutoRange(false), RangeState::Auto) => RangeState::Unknown,
            (_, state) => state,
        }
    }

    /// The full scale and the resolution a reading of `current_a` was taken with.
    fn of_reading(self, current_a: f64) -> (Option<f64>, Option<f64>) {
        match self {
            RangeState::Unknown => (None, None),
            RangeState::Fixed(r) => (Some(r), Some(r / codec::COUNTS_PER_RANGE)),
            RangeState::Auto => (
                None,
                codec::range_holding(current_a).map(|r| r / codec::COUNTS_PER_RANGE),
            ),
        }
    }
}

impl<T: Transport> Keithley6485<T> {
    pub fn new(transport: T, name: &str, timing: ExchangeTiming) -> Self {
        Keithley6485 {
            link: Link::new(
                transport,
                DeviceName(format!("Keithley 6485 {name}")),
                timing,
            ),
            range: RangeState::Unknown,
        }
    }

    pub fn transport(&self) -> &T {
        self.link.transport()
    }

    pub fn into_transport(self) -> T {
        self.link.into_transport()
    }

    /// Sends setting commands (no replies), then reads the error queue once.
    #[tracing::instrument(skip(self), fields(device = %self.link.device()), err)]
    pub async fn set(&mut self, cmds: &[Command]) -> Result<(), DeviceFault> {
        // The range the group sets holds once the meter has taken it all; until then (and for
        // good if it refuses any part) it may be anywhere.
        let before = self.range;
        if cmds.iter().any(RangeState::moved_by) {
            self.range = RangeState::Unknown;
        }
        for c in cmds {
            self.link.send_only(&codec::encode(c)).await?;
        }
        self.check_errors().await?;
        self.range = cmds.iter().fold(before, RangeState::after);
        Ok(())
    }

    /// `SYST:ERR?` until the queue is empty; the first error is the fault.
    pub async fn check_errors(&mut self) -> Result<(), DeviceFault> {
        let req = codec::encode(&Command::NextError);
        let (code, message) = self
            .link
            .transact(&req, true, line_end(codec::REPLY_END), |line| {
                Ok::<_, ReplyError>(Verdict::Done(codec::decode_error(line)?))
            })
            .await?;
        if code == 0 {
            return Ok(());
        }
        Err(DeviceFault::Device {
            device: self.link.device().clone(),
            command: "SYST:ERR?".into(),
            code: codec::error_code(code, &message),
        })
    }

    pub async fn identify(&mut self) -> Result<String, DeviceFault> {
        let req = codec::encode(&Command::Identify);
        self.link
            .transact(&req, true, line_end(codec::REPLY_END), |line| {
                Ok::<_, ReplyError>(Verdict::Done(codec::reply_text(line)?.to_owned()))
            })
            .await
    }

    /// The manual's zero-correction sequence, then autorange, NPLC and reading-only replies.
    pub async fn zero_correct_and_configure(&mut self, nplc: f64) -> Result<(), DeviceFault> {
        self.set(&[
            Command::ZeroCheck(true),
            Command::Range(2e-9),
            Command::Init,
            Command::ZeroCorrectAcquire,
            Command::ZeroCorrect(true),
            Command::AutoRange(true),
            Command::Nplc(nplc),
            Command::ReadingOnly,
            Command::ZeroCheck(false),
        ])
        .await
    }

    /// One `READ?`; overflow is [`DeviceFault::OverRange`], invalid data a device error. The
    /// reading's range and resolution are those the driver's commands set (under autorange, of
    /// the range that holds the reading); unknown before it has set any.
    #[tracing::instrument(skip(self), fields(device = %self.link.device()), err)]
    pub async fn read_current(&mut self) -> Result<CurrentReading, DeviceFault> {
        let req = codec::encode(&Command::Read);
        let range = self.range;
        self.link
            .transact(
                &req,
                true,
                line_end(codec::REPLY_END),
                |line| match codec::decode_reading(line)? {
                    Reading::Current { current_a } => {
                        let (range_full_scale_a, resolution_a) = range.of_reading(current_a);
                        Ok(Verdict::Done(CurrentReading {
                            current_a,
                            range_full_scale_a,
                            resolution_a,
                        }))
                    }
                    Reading::Overflow => Err(ReplyError::OverRange),
                    Reading::Invalid => Err(ReplyError::Device(codec::error_code(
                        991,
                        "invalid reading +9.91E37",
                    ))),
                },
            )
            .await
    }
}
