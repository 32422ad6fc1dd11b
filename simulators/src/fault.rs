//! Faults a test asks a simulator for: data, never chance. Each applies to the next request that
//! would be answered. The port-level ones act on the bytes; the device-level ones change the
//! device's state (a meter that drops out of remote mode stays out until power-cycled).

use std::time::Duration;

#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// The request is taken (state changes) but no reply is sent.
    NoReply,
    /// Byte `at_byte` of the reply is replaced by `#`.
    Garble { at_byte: usize },
    /// Only the first `keep` bytes of the reply are sent.
    Partial { keep: usize },
    /// The reply comes this much later (sim time).
    Delay(Duration),
    /// The pty closes instead of replying; a new one appears under the same link path.
    Disconnect,
    /// After the reply, these bytes arrive unasked and sit in the host's input buffer.
    Stale(Vec<u8>),
    /// The next measurement is over range.
    OverRange,
    /// The meter leaves remote mode and ignores everything (LS-100 "sulking", T-10A power loss).
    DropOutOfRemote,
    /// T-10A: the battery-low flag comes on.
    BatteryLow,
    /// Zaber: every axis of the chain stalls where it is and reports `FS` until its next move.
    Stall,
}
