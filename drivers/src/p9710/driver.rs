//! Async P-9710 driver: settings lines acknowledged by an empty line; each current read together
//! with the range it was taken on (`MA;GR`), so values read during a range change can be told.

use std::time::Duration;

use super::codec::{self, Command, Reply};
use crate::exchange::{ExchangeTiming, Link, ReplyError, Verdict, line_end};
use crate::fault::{DeviceFault, DeviceName, FrameError};
use crate::photocurrent::CurrentReading;
use crate::transport::Transport;

/// Reply deadline = integration time + margin; 100 ms integration by default.
pub const DEFAULT_TIMING: ExchangeTiming = ExchangeTiming::new(Duration::from_millis(600));

#[derive(Debug)]
pub struct P9710<T> {
    link: Link<T>,
}

impl<T: Transport> P9710<T> {
    pub fn new(transport: T, name: &str, timing: ExchangeTiming) -> Self {
        P9710 {
            link: Link::new(transport, DeviceName(format!("P-9710 {name}")), timing),
        }
    }

    pub fn transport(&self) -> &T {
        self.link.transport()
    }

    pub fn into_transport(self) -> T {
        self.link.into_transport()
    }

    /// Sends one line of commands and returns its answers. Every P-9710 command is a read or
    /// an absolute setting, so every line may be repeated.
    pub async fn line(&mut self, cmds: &[Command]) -> Result<Vec<String>, DeviceFault> {
        self.line_with(cmds, |a| Ok(a.to_vec())).await
    }

    /// As [`Self::line`], with the answers parsed inside the exchange: an answer that does not
    /// parse (a garbled digit) is a damaged reply, and the line is sent again.
    #[tracing::instrument(skip(self, parse), fields(device = %self.link.device()), err)]
    async fn line_with<R>(
        &mut self,
        cmds: &[Command],
        parse: impl Fn(&[String]) -> Result<R, FrameError>,
    ) -> Result<R, DeviceFault> {
        let request = codec::encode(cmds).map_err(|source| DeviceFault::Protocol {
            device: self.link.device().clone(),
            command: format!("{cmds:?}"),
            raw: String::new(),
            source,
        })?;
        let expected = cmds.iter().filter(|c| c.answers()).count();
        self.link
            .transact(
                &request,
                true,
                line_end(codec::TERMINATOR),
                |line| match codec::decode(line)? {
                    Reply::Error(16) => Err(ReplyError::OverRange),
                    Reply::Error(32) => Err(ReplyError::UnderRange),
                    Reply::Error(mask) => Err(ReplyError::Device(codec::device_code(mask))),
                    Reply::Answers(a) if a.len() == expected => Ok(Verdict::Done(parse(&a)?)),
                    Reply::Answers(a) => Err(ReplyError::Frame(FrameError::field(
                        "answers",
                        "one per answering command",
                        a.join(";"),
                    ))),
                },
            )
            .await
    }

    /// Autorange on, integration time, offset zero: the usual start.
    pub async fn configure(
        &mut self,
        autorange: bool,
        integration_ms: f64,
    ) -> Result<(), DeviceFault> {
        let tenths = (integration_ms * 10.0).round().clamp(1.0, 59_999.0) as u32;
        self.line(&[
            Command::SetAutorange(autorange),
            Command::SetIntegration { tenths_ms: tenths },
        ])
        .await
        .map(|_| ())
    }

    pub async fn set_range(&mut self, range: u8) -> Result<(), DeviceFault> {
        if range >= codec::RANGES {
            return Err(DeviceFault::Limit {
                device: self.link.device().clone(),
                what: "range",
                value: f64::from(range),
                lo: 0.0,
                hi: 7.0,
            });
        }
        self.line(&[Command::SetRange(range)]).await.map(|_| ())
    }

    /// One photocurrent reading with its range.
    pub async fn read_current(&mut self) -> Result<CurrentReading, DeviceFault> {
        self.line_with(&[Command::MeasureCurrent, Command::GetRange], |a| {
            let current_a = codec::parse_current(&a[0])?;
            let range = codec::parse_range(&a[1])?;
            let full_scale = codec::range_full_scale_a(range);
            Ok(CurrentReading {
                current_a,
                range_full_scale_a: Some(full_scale),
                resolution_a: Some(full_scale / codec::COUNTS_PER_RANGE),
            })
        })
        .await
    }

    pub async fn identify(&mut self) -> Result<String, DeviceFault> {
        Ok(self.line(&[Command::Identify]).await?.remove(0))
    }
}
