//! Hardware tier: ignored by default. Name the port of each attached instrument in its variable
//! (`GONIO_HW_LS100`, `GONIO_HW_T10A`, `GONIO_HW_P9710`, `GONIO_HW_K6485`, `GONIO_HW_ZABER`, e.g.
//! `GONIO_HW_LS100=/dev/serial/by-id/usb-FTDI_...`) and run
//! `cargo test -p gonio-drivers --test hardware -- --ignored --nocapture`; instruments whose
//! variable is unset are skipped.

use std::time::Duration;

use gonio_drivers::transport::SerialTransport;

fn port(var: &str) -> Option<String> {
    std::env::var(var).ok().filter(|v| !v.is_empty())
}

#[tokio::test]
#[ignore = "needs the instrument on a serial port named by its GONIO_HW_* variable"]
async fn ls100_on_hardware() {
    let Some(path) = port("GONIO_HW_LS100") else {
        return;
    };
    let t = SerialTransport::open(&path, gonio_drivers::ls100::codec::PORT).unwrap();
    let mut m =
        gonio_drivers::ls100::Ls100::new(t, &path, gonio_drivers::ls100::driver::DEFAULT_TIMING);
    m.set_mode(gonio_drivers::ls100::codec::Mode::Absolute)
        .await
        .unwrap();
    eprintln!("LS-100: {:?}", m.measure().await.unwrap());
}

#[tokio::test]
#[ignore = "needs the instrument on a serial port named by its GONIO_HW_* variable"]
async fn t10a_on_hardware() {
    let Some(path) = port("GONIO_HW_T10A") else {
        return;
    };
    let t = SerialTransport::open(&path, gonio_drivers::t10a::codec::PORT).unwrap();
    let mut m =
        gonio_drivers::t10a::T10a::new(t, &path, gonio_drivers::t10a::driver::T10aTiming::SPEC);
    m.enter_pc_mode().await.unwrap();
    eprintln!("T-10A head 00: {} lx", m.illuminance_lx(0).await.unwrap());
}

#[tokio::test]
#[ignore = "needs the instrument on a serial port named by its GONIO_HW_* variable"]
async fn p9710_on_hardware() {
    let Some(path) = port("GONIO_HW_P9710") else {
        return;
    };
    let t = SerialTransport::open(&path, gonio_drivers::p9710::codec::PORT).unwrap();
    let mut d =
        gonio_drivers::p9710::P9710::new(t, &path, gonio_drivers::p9710::driver::DEFAULT_TIMING);
    eprintln!("P-9710: {}", d.identify().await.unwrap());
    d.configure(true, 100.0).await.unwrap();
    eprintln!("P-9710: {:?}", d.read_current().await.unwrap());
}

#[tokio::test]
#[ignore = "needs the instrument on a serial port named by its GONIO_HW_* variable"]
async fn keithley6485_on_hardware() {
    let Some(path) = port("GONIO_HW_K6485") else {
        return;
    };
    let t = SerialTransport::open(&path, gonio_drivers::keithley6485::codec::PORT).unwrap();
    let mut k = gonio_drivers::keithley6485::Keithley6485::new(
        t,
        &path,
        gonio_drivers::keithley6485::driver::DEFAULT_TIMING,
    );
    eprintln!("6485: {}", k.identify().await.unwrap());
    k.zero_correct_and_configure(1.0).await.unwrap();
    eprintln!("6485: {:?}", k.read_current().await.unwrap());
}

/// Reads the position of device 1 axis 1; moves nothing.
#[tokio::test]
#[ignore = "needs the instrument on a serial port named by its GONIO_HW_* variable"]
async fn zaber_on_hardware() {
    let Some(path) = port("GONIO_HW_ZABER") else {
        return;
    };
    let t = SerialTransport::open(&path, gonio_drivers::zaber::codec::PORT).unwrap();
    let mut z =
        gonio_drivers::zaber::Zaber::new(t, &path, gonio_drivers::zaber::driver::DEFAULT_TIMING);
    z.move_timeout = Duration::from_secs(5);
    eprintln!(
        "Zaber 1/1 at {} microsteps, {:?}",
        z.position_steps(1, 1).await.unwrap(),
        z.poll(1, 1).await.unwrap()
    );
}
