//! What the goniophotometer and the service need from each kind of instrument, whatever its make:
//! a luminance meter, an illuminance photometer, a photocurrent detector and a motion axis. The
//! drivers implement these; a lab swaps a P-9710 for a Keithley 6485 without touching the scan.

use std::future::Future;

use crate::fault::DeviceFault;
use crate::photocurrent::CurrentReading;
use crate::transport::Transport;

pub trait LuminanceMeter: Send {
    fn luminance_cd_m2(&mut self) -> impl Future<Output = Result<f64, DeviceFault>> + Send;
}

pub trait Photometer: Send {
    fn illuminance_lx(&mut self) -> impl Future<Output = Result<f64, DeviceFault>> + Send;
}

/// A photocurrent detector that ranges by itself across its decades.
pub trait Detector: Send {
    fn read_current(&mut self) -> impl Future<Output = Result<CurrentReading, DeviceFault>> + Send;
}

/// One motion axis in physical units (degrees or millimetres).
pub trait MotionAxis: Send + Sync {
    /// Starts a move to an absolute position and returns once the axis took it.
    fn start_move(&self, target: f64) -> impl Future<Output = Result<(), DeviceFault>> + Send;
    /// Waits until the axis stands still.
    fn wait(&self) -> impl Future<Output = Result<(), DeviceFault>> + Send;
    fn position(&self) -> impl Future<Output = Result<f64, DeviceFault>> + Send;
    fn home(&self) -> impl Future<Output = Result<(), DeviceFault>> + Send;
}

impl<T: Transport> LuminanceMeter for crate::ls100::Ls100<T> {
    async fn luminance_cd_m2(&mut self) -> Result<f64, DeviceFault> {
        self.measure_luminance_cd_m2().await
    }
}

/// The T-10A's head 00 as a photometer (a single head, or the lamp monitor of a chain).
impl<T: Transport> Photometer for crate::t10a::T10a<T> {
    async fn illuminance_lx(&mut self) -> Result<f64, DeviceFault> {
        crate::t10a::T10a::illuminance_lx(self, 0).await
    }
}

impl<T: Transport> Detector for crate::p9710::P9710<T> {
    async fn read_current(&mut self) -> Result<CurrentReading, DeviceFault> {
        crate::p9710::P9710::read_current(self).await
    }
}

impl<T: Transport> Detector for crate::keithley6485::Keithley6485<T> {
    async fn read_current(&mut self) -> Result<CurrentReading, DeviceFault> {
        crate::keithley6485::Keithley6485::read_current(self).await
    }
}

impl<T: Transport + 'static> MotionAxis for crate::zaber::ZaberAxis<T> {
    async fn start_move(&self, target: f64) -> Result<(), DeviceFault> {
        crate::zaber::ZaberAxis::start_move(self, target).await
    }
    async fn wait(&self) -> Result<(), DeviceFault> {
        crate::zaber::ZaberAxis::wait(self).await
    }
    async fn position(&self) -> Result<f64, DeviceFault> {
        crate::zaber::ZaberAxis::position(self).await
    }
    async fn home(&self) -> Result<(), DeviceFault> {
        crate::zaber::ZaberAxis::home(self).await
    }
}

/// Either photocurrent meter behind one type, chosen by configuration at run time.
#[derive(Debug)]
pub enum PhotocurrentMeter<T> {
    P9710(crate::p9710::P9710<T>),
    Keithley6485(crate::keithley6485::Keithley6485<T>),
}

impl<T: Transport> Detector for PhotocurrentMeter<T> {
    async fn read_current(&mut self) -> Result<CurrentReading, DeviceFault> {
        match self {
            PhotocurrentMeter::P9710(d) => d.read_current().await,
            PhotocurrentMeter::Keithley6485(d) => d.read_current().await,
        }
    }
}
