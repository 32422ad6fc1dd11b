//! Serial ports with the settings each instrument needs (baud, data bits, parity, stop bits, flow
//! control, modem lines RTS and DTR). The enums mirror serialport-rs `src/lib.rs`; they are ours so
//! that transcripts can carry them as JSON.

use std::io;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use serialport::SerialPort;

use super::{Transport, TtyIo};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Parity {
    None,
    Even,
    Odd,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FlowControl {
    None,
    /// XON/XOFF.
    Software,
    /// RTS/CTS.
    Hardware,
}

/// Line settings of one port. Each device's codec names its own as a constant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PortSettings {
    pub baud: u32,
    pub data_bits: u8,
    pub parity: Parity,
    pub stop_bits: u8,
    pub flow: FlowControl,
    /// Drive RTS to this level after opening (`None`: leave it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rts: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dtr: Option<bool>,
}

impl PortSettings {
    /// 8 data bits, no parity, 1 stop bit, no flow control.
    pub const fn eight_n_one(baud: u32) -> Self {
        PortSettings {
            baud,
            data_bits: 8,
            parity: Parity::None,
            stop_bits: 1,
            flow: FlowControl::None,
            rts: None,
            dtr: None,
        }
    }

    /// The serialport builder these settings describe.
    pub fn builder(&self, path: &Path) -> io::Result<serialport::SerialPortBuilder> {
        let data_bits = match self.data_bits {
            5 => serialport::DataBits::Five,
            6 => serialport::DataBits::Six,
            7 => serialport::DataBits::Seven,
            8 => serialport::DataBits::Eight,
            n => return Err(invalid(format!("data bits {n}: expected 5..=8"))),
        };
        let stop_bits = match self.stop_bits {
            1 => serialport::StopBits::One,
            2 => serialport::StopBits::Two,
            n => return Err(invalid(format!("stop bits {n}: expected 1 or 2"))),
        };
        let parity = match self.parity {
            Parity::None => serialport::Parity::None,
            Parity::Even => serialport::Parity::Even,
            Parity::Odd => serialport::Parity::Odd,
        };
        let flow = match self.flow {
            FlowControl::None => serialport::FlowControl::None,
            FlowControl::Software => serialport::FlowControl::Software,
            FlowControl::Hardware => serialport::FlowControl::Hardware,
        };
        Ok(serialport::new(path.to_string_lossy(), self.baud)
            .data_bits(data_bits)
            .stop_bits(stop_bits)
            .parity(parity)
            .flow_control(flow)
            .timeout(Duration::from_millis(100)))
    }
}

fn invalid(msg: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, msg)
}

/// A serial port (or the slave end of a pseudo-terminal, which opens the same way).
#[derive(Debug)]
pub struct SerialTransport {
    path: PathBuf,
    settings: PortSettings,
    io: Option<TtyIo>,
}

impl SerialTransport {
    /// Opens `path` with `settings` and drives the modem lines they ask for.
    pub fn open(path: impl Into<PathBuf>, settings: PortSettings) -> io::Result<Self> {
        let path = path.into();
        let io = open_io(&path, &settings)?;
        Ok(SerialTransport {
            path,
            settings,
            io: Some(io),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn settings(&self) -> &PortSettings {
        &self.settings
    }

    /// The line settings the operating system reports for the open port (read back from termios).
    pub fn applied_settings(&mut self) -> io::Result<PortSettings> {
        let io = self
            .io
            .as_mut()
            .ok_or_else(|| io::Error::from(io::ErrorKind::NotConnected))?;
        let port = io.port_mut();
        let data_bits = match port.data_bits()? {
            serialport::DataBits::Five => 5,
            serialport::DataBits::Six => 6,
            serialport::DataBits::Seven => 7,
            serialport::DataBits::Eight => 8,
        };
        let parity = match port.parity()? {
            serialport::Parity::None => Parity::None,
            serialport::Parity::Even => Parity::Even,
            serialport::Parity::Odd => Parity::Odd,
        };
        let stop_bits = match port.stop_bits()? {
            serialport::StopBits::One => 1,
            serialport::StopBits::Two => 2,
        };
        let flow = match port.flow_control()? {
            serialport::FlowControl::None => FlowControl::None,
            serialport::FlowControl::Software => FlowControl::Software,
            serialport::FlowControl::Hardware => FlowControl::Hardware,
        };
        Ok(PortSettings {
            baud: port.baud_rate()?,
            data_bits,
            parity,
            stop_bits,
            flow,
            rts: self.settings.rts,
            dtr: self.settings.dtr,
        })
    }

    fn io(&mut self) -> io::Result<&mut TtyIo> {
        self.io
            .as_mut()
            .ok_or_else(|| io::Error::new(io::ErrorKind::BrokenPipe, "port closed"))
    }
}

fn open_io(path: &Path, settings: &PortSettings) -> io::Result<TtyIo> {
    let mut port = settings
        .builder(path)?
        .open_native()
        .map_err(io::Error::from)?;
    // The LS-100 stalls unless the host asserts RTS (reference/instruments.md 1.1). Pseudo-terminals
    // have no modem lines; there the request fails and only a debug event says so.
    if let Some(level) = settings.rts
        && let Err(e) = port.write_request_to_send(level)
    {
        tracing::debug!(path = %path.display(), error = %e, "RTS not settable (pseudo-terminal?)");
    }
    if let Some(level) = settings.dtr
        && let Err(e) = port.write_data_terminal_ready(level)
    {
        tracing::debug!(path = %path.display(), error = %e, "DTR not settable (pseudo-terminal?)");
    }
    let _ = port.clear(serialport::ClearBuffer::All);
    TtyIo::new(port)
}

impl Transport for SerialTransport {
    async fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.io()?.write_all(bytes)
    }

    async fn read_some(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        match self.io.as_mut() {
            Some(io) => io.read_some(buf, timeout).await,
            None => Ok(0),
        }
    }

    async fn discard_input(&mut self) -> io::Result<Vec<u8>> {
        let io = self.io()?;
        let _ = io.port_mut().clear(serialport::ClearBuffer::Input);
        io.discard_input()
    }

    async fn reopen(&mut self) -> io::Result<()> {
        self.io = None;
        self.io = Some(open_io(&self.path, &self.settings)?);
        tracing::info!(path = %self.path.display(), "port reopened");
        Ok(())
    }
}
