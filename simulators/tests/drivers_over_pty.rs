//! The real drivers against the simulators over pseudo-terminals, and every simulator fault: the
//! driver reports the typed fault, recovers where it can, and never returns a stale or garbled value.

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use gonio_drivers::DeviceFault;
use gonio_drivers::exchange::ExchangeTiming;
use gonio_drivers::keithley6485::{self, Keithley6485};
use gonio_drivers::ls100::{self, Ls100, codec::Mode};
use gonio_drivers::p9710::{self, P9710};
use gonio_drivers::t10a::{self, T10a, driver::T10aTiming};
use gonio_drivers::transport::{PortSettings, SerialTransport};
use gonio_drivers::zaber::{self, Zaber};
use gonio_sim::keithley6485::Keithley6485Sim;
use gonio_sim::ls100::Ls100Sim;
use gonio_sim::p9710::P9710Sim;
use gonio_sim::t10a::T10aSim;
use gonio_sim::zaber::{AxisState, ZaberSim};
use gonio_sim::{Fault, SimClock, SimDevice, SimPort};

const SPEED: f64 = 50.0;
const BOUND: Duration = Duration::from_secs(30);

fn link(name: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!("gonio-sim-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(format!("{name}-{}", N.fetch_add(1, Ordering::Relaxed)))
}

fn timing() -> ExchangeTiming {
    ExchangeTiming {
        reply_timeout: Duration::from_millis(400),
        quiet: Duration::from_millis(3),
        retries: 2,
        reopen_attempts: 40,
        reopen_backoff: Duration::from_millis(25),
    }
}

fn t10a_timing() -> T10aTiming {
    T10aTiming {
        exchange: timing(),
        ..T10aTiming::SPEC.scaled(SPEED)
    }
}

/// A simulator on a fresh link, its clock at `SPEED`.
async fn spawn<D: SimDevice>(device: D, name: &str) -> SimPort {
    SimPort::spawn(device, SimClock::new(SPEED), link(name))
        .await
        .unwrap()
}

fn open(sim: &SimPort, settings: PortSettings) -> SerialTransport {
    SerialTransport::open(sim.path(), settings).unwrap()
}

async fn ls100() -> (SimPort, Ls100<SerialTransport>) {
    let sim = spawn(
        Ls100Sim::new(Box::new(|t: Duration| 100.0 + t.as_secs_f64())),
        "ls100",
    )
    .await;
    let port = open(&sim, ls100::codec::PORT);
    (sim, Ls100::new(port, "sim", timing()))
}

async fn bounded<F: std::future::Future>(f: F) -> F::Output {
    tokio::time::timeout(BOUND, f)
        .await
        .expect("test bound exceeded")
}

#[tokio::test]
async fn ls100_measures_and_recovers_from_port_faults() {
    bounded(async {
        let (sim, mut m) = ls100().await;
        m.set_mode(Mode::Absolute).await.unwrap();
        let first = m.measure_luminance_cd_m2().await.unwrap();
        assert!((100.0..200.0).contains(&first), "{first}");
        for fault in [
            Fault::NoReply,
            Fault::Garble { at_byte: 12 },
            Fault::Partial { keep: 8 },
            Fault::Disconnect,
        ] {
            sim.inject(fault.clone());
            let v = m
                .measure_luminance_cd_m2()
                .await
                .unwrap_or_else(|e| panic!("{fault:?}: {e}"));
            assert!((100.0..200.0).contains(&v), "{fault:?}: {v}");
        }
    })
    .await;
}

#[tokio::test]
async fn ls100_stale_bytes_are_flushed_not_returned() {
    bounded(async {
        let (sim, mut m) = ls100().await;
        m.set_mode(Mode::Absolute).await.unwrap();
        sim.inject(Fault::Stale(b"OK00,CcPH999999\r\n".to_vec()));
        m.measure().await.unwrap();
        tokio::time::sleep(Duration::from_millis(20)).await;
        let v = m.measure_luminance_cd_m2().await.unwrap();
        assert!(v < 1000.0, "took the stale reply: {v}");
    })
    .await;
}

#[tokio::test]
async fn ls100_over_range_and_dropping_out_of_remote_mode_are_typed() {
    bounded(async {
        let (sim, mut m) = ls100().await;
        sim.inject(Fault::OverRange);
        assert!(matches!(
            m.measure().await,
            Err(DeviceFault::OverRange { .. })
        ));
        sim.inject(Fault::DropOutOfRemote);
        let e = m.measure().await.unwrap_err();
        assert!(matches!(e, DeviceFault::NotRemote { .. }), "{e}");
    })
    .await;
}

#[tokio::test]
async fn t10a_reads_heads_simultaneously_and_reports_its_status_flags() {
    bounded(async {
        let source = Box::new(|head: u8, _t: Duration| if head == 0 { 621.0 } else { 12.34 });
        let sim = spawn(T10aSim::new(&[0, 1], source), "t10a").await;
        let port = open(&sim, t10a::codec::PORT);
        let mut m = T10a::new(port, "sim", t10a_timing());
        m.enter_pc_mode().await.unwrap();
        assert_eq!(m.illuminance_lx(0).await.unwrap(), 621.0);
        let both = m.read_simultaneous(&[0, 1]).await.unwrap();
        assert_eq!(
            both.iter().map(|r| r.illuminance_lx).collect::<Vec<_>>(),
            vec![Some(621.0), Some(12.34)]
        );
        sim.inject(Fault::Garble { at_byte: 12 });
        assert_eq!(
            m.illuminance_lx(0).await.unwrap(),
            621.0,
            "bad BCC is retried"
        );
        sim.inject(Fault::OverRange);
        assert!(matches!(
            m.illuminance_lx(0).await,
            Err(DeviceFault::OverRange { .. })
        ));
        sim.inject(Fault::BatteryLow);
        assert!(matches!(
            m.illuminance_lx(0).await,
            Err(DeviceFault::Device { .. })
        ));
    })
    .await;
}

#[tokio::test]
async fn t10a_settles_after_an_auto_range_change() {
    bounded(async {
        let brighter = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let b = Arc::clone(&brighter);
        let source = Box::new(move |_h: u8, _t: Duration| {
            if b.load(Ordering::Relaxed) {
                6210.0
            } else {
                621.0
            }
        });
        let sim = spawn(T10aSim::new(&[0], source), "t10a").await;
        let port = open(&sim, t10a::codec::PORT);
        let mut m = T10a::new(port, "sim", t10a_timing());
        m.enter_pc_mode().await.unwrap();
        assert_eq!(m.illuminance_lx(0).await.unwrap(), 621.0);
        brighter.store(true, Ordering::Relaxed);
        // Past the current 500 ms measurement (10 ms wall at x50), so the meter measures anew.
        tokio::time::sleep(Duration::from_millis(50)).await;
        // The stale first value on the new range (620 lx) is never returned.
        assert_eq!(m.illuminance_lx(0).await.unwrap(), 6210.0);
    })
    .await;
}

#[tokio::test]
async fn p9710_and_keithley_read_currents_over_seven_decades() {
    bounded(async {
        let current = Arc::new(Mutex::new(1.0e-3));
        let c1 = Arc::clone(&current);
        let c2 = Arc::clone(&current);
        let p = spawn(
            P9710Sim::new(Box::new(move |_| *c1.lock().unwrap())),
            "p9710",
        )
        .await;
        let k = spawn(
            Keithley6485Sim::new(Box::new(move |_| *c2.lock().unwrap())),
            "k6485",
        )
        .await;
        let mut pd = P9710::new(open(&p, p9710::codec::PORT), "sim", timing());
        let mut kd = Keithley6485::new(open(&k, keithley6485::codec::PORT), "sim", timing());
        pd.configure(true, 100.0).await.unwrap();
        kd.zero_correct_and_configure(1.0).await.unwrap();
        for exp in 3..=10 {
            let i = 1.5 * 10f64.powi(-exp);
            *current.lock().unwrap() = i;
            let a = pd.read_current().await.unwrap();
            let b = kd.read_current().await.unwrap();
            assert!((a.current_a - i).abs() <= i * 1e-3, "P-9710 at {i}: {a:?}");
            assert!(
                (b.current_a - i).abs() <= i * 1e-3 + 1e-14,
                "6485 at {i}: {b:?}"
            );
            assert!(a.range_full_scale_a.unwrap() >= i);
        }
        *current.lock().unwrap() = 5e-3;
        assert!(matches!(
            pd.read_current().await,
            Err(DeviceFault::OverRange { .. })
        ));
        k.inject(Fault::OverRange);
        assert!(matches!(
            kd.read_current().await,
            Err(DeviceFault::OverRange { .. })
        ));
        k.inject(Fault::NoReply);
        *current.lock().unwrap() = 1e-9;
        assert!(
            (kd.read_current().await.unwrap().current_a - 1e-9).abs() < 1e-13,
            "READ? repeated"
        );
    })
    .await;
}

#[tokio::test]
async fn zaber_homes_moves_polls_and_reopens_after_a_disconnect() {
    bounded(async {
        let axes = Arc::new(Mutex::new(vec![
            AxisState::new(1, 0, 200_000, 100_000.0),
            AxisState::new(2, -50_000, 50_000, 100_000.0),
        ]));
        let sim = spawn(ZaberSim::new(Arc::clone(&axes)), "zaber").await;
        let mut z = Zaber::new(open(&sim, zaber::codec::PORT), "sim", timing());
        z.poll_interval = Duration::from_millis(2);
        let e = z.move_abs(1, 1, 1000).await.unwrap_err();
        assert!(
            matches!(&e, DeviceFault::Device { code, .. } if code.code.contains("WR")),
            "moves before homing are refused: {e}"
        );
        z.home(1, 1).await.unwrap();
        z.home(2, 1).await.unwrap();
        z.move_abs(1, 1, 150_000).await.unwrap();
        z.move_abs(2, 1, -40_000).await.unwrap();
        z.wait_idle(1, 1).await.unwrap();
        z.wait_idle(2, 1).await.unwrap();
        assert_eq!(z.position_steps(1, 1).await.unwrap(), 150_000);
        assert_eq!(z.position_steps(2, 1).await.unwrap(), -40_000);
        assert!(
            matches!(
                z.move_abs(2, 1, 90_000).await,
                Err(DeviceFault::Device { .. })
            ),
            "beyond the limit"
        );
        sim.inject(Fault::Disconnect);
        assert_eq!(
            z.position_steps(1, 1).await.unwrap(),
            150_000,
            "reopened and asked again"
        );
        sim.inject(Fault::Garble { at_byte: 5 });
        assert_eq!(
            z.position_steps(2, 1).await.unwrap(),
            -40_000,
            "checksum caught the garbled reply"
        );
        sim.inject(Fault::Disconnect);
        let e = z.move_rel(1, 1, 10).await.unwrap_err();
        assert!(
            matches!(e, DeviceFault::Disconnected { .. }),
            "relative moves are never repeated: {e}"
        );
        // The device took the move before the link dropped: it ran once, not twice.
        assert_eq!(z.position_steps(1, 1).await.unwrap(), 150_010);
    })
    .await;
}

#[tokio::test]
async fn a_reply_later_than_the_deadline_is_a_timeout_and_never_read_as_the_next_answer() {
    bounded(async {
        let sim = spawn(Ls100Sim::new(Box::new(|_| 100.0)), "ls100").await;
        let port = open(&sim, ls100::codec::PORT);
        let mut m = Ls100::new(
            port,
            "sim",
            ExchangeTiming {
                retries: 0,
                ..timing()
            },
        );
        m.set_mode(Mode::Absolute).await.unwrap();
        m.measure().await.unwrap();
        // 30 s of sim time = 600 ms wall, past the 400 ms deadline.
        sim.inject(Fault::Delay(Duration::from_secs(30)));
        let started = std::time::Instant::now();
        let e = m.read_displayed().await.unwrap_err();
        assert!(matches!(e, DeviceFault::Timeout { .. }), "{e}");
        assert!(
            started.elapsed() < Duration::from_secs(2),
            "one attempt of 400 ms, not more: {:?}",
            started.elapsed()
        );
        // The late reply arrives after the deadline; the next command flushes it and reads its own.
        tokio::time::sleep(Duration::from_millis(700)).await;
        m.set_mode(Mode::Relative).await.unwrap();
        let r = m.measure().await.unwrap();
        assert!(
            matches!(r.value, gonio_drivers::ls100::codec::Value::Relative { .. }),
            "{r:?}"
        );
    })
    .await;
}

#[tokio::test]
async fn a_t10a_that_lost_pc_mode_times_out_and_recovers_after_re_entry() {
    bounded(async {
        let sim = spawn(T10aSim::new(&[0], Box::new(|_, _| 621.0)), "t10a").await;
        let port = open(&sim, t10a::codec::PORT);
        let mut m = T10a::new(port, "sim", t10a_timing());
        m.enter_pc_mode().await.unwrap();
        assert_eq!(m.illuminance_lx(0).await.unwrap(), 621.0);
        sim.inject(Fault::DropOutOfRemote);
        assert!(matches!(
            m.illuminance_lx(0).await,
            Err(DeviceFault::Timeout { .. })
        ));
        m.enter_pc_mode().await.unwrap();
        assert_eq!(m.illuminance_lx(0).await.unwrap(), 621.0);
    })
    .await;
}

#[tokio::test]
async fn a_stalled_axis_is_a_typed_fault_and_the_next_move_clears_it() {
    bounded(async {
        let axes = Arc::new(Mutex::new(vec![AxisState::new(1, 0, 200_000, 1_000.0)]));
        let sim = spawn(ZaberSim::new(Arc::clone(&axes)), "zaber").await;
        let mut z = Zaber::new(open(&sim, zaber::codec::PORT), "sim", timing());
        z.poll_interval = Duration::from_millis(2);
        z.home(1, 1).await.unwrap();
        z.move_abs(1, 1, 200_000).await.unwrap();
        sim.inject(Fault::Stall);
        let e = z.wait_idle(1, 1).await.unwrap_err();
        assert!(
            matches!(&e, DeviceFault::Device { code, .. } if code.code == "FS"),
            "{e}"
        );
        let stopped = z.position_steps(1, 1).await;
        assert!(
            matches!(stopped, Err(DeviceFault::Device { .. })),
            "FS stays until the next move: {stopped:?}"
        );
        z.move_abs(1, 1, 0).await.unwrap();
        z.wait_idle(1, 1).await.unwrap();
        assert_eq!(z.position_steps(1, 1).await.unwrap(), 0);
    })
    .await;
}

/// Every driver, every port-level fault: the next read still returns the device's true value.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_driver_recovers_from_every_port_fault() {
    bounded(async {
        let faults = |stale: &[u8]| {
            vec![
                Fault::NoReply,
                Fault::Garble { at_byte: 3 },
                Fault::Partial { keep: 5 },
                Fault::Disconnect,
                Fault::Stale(stale.to_vec()),
            ]
        };
        let t = ExchangeTiming {
            reply_timeout: Duration::from_millis(250),
            ..timing()
        };

        let sim = spawn(Ls100Sim::new(Box::new(|_| 321.5)), "m-ls100").await;
        let mut d = Ls100::new(open(&sim, ls100::codec::PORT), "sim", t.clone());
        for f in faults(b"OK00,CcPH999999\r\n") {
            sim.inject(f.clone());
            assert_eq!(
                d.measure_luminance_cd_m2()
                    .await
                    .unwrap_or_else(|e| panic!("LS-100 {f:?}: {e}")),
                321.5,
                "LS-100 {f:?}"
            );
            tokio::time::sleep(Duration::from_millis(5)).await;
        }

        let sim = spawn(T10aSim::new(&[0], Box::new(|_, _| 621.0)), "m-t10a").await;
        let mut d = T10a::new(
            open(&sim, t10a::codec::PORT),
            "sim",
            T10aTiming {
                exchange: t.clone(),
                ..T10aTiming::SPEC.scaled(SPEED)
            },
        );
        d.enter_pc_mode().await.unwrap();
        d.illuminance_lx(0).await.unwrap();
        let mut data = [b' '; 18];
        data[..6].copy_from_slice(b"+99995");
        for f in faults(&t10a::codec::frame(0, 10, b"0 50", Some(&data))) {
            sim.inject(f.clone());
            assert_eq!(
                d.illuminance_lx(0)
                    .await
                    .unwrap_or_else(|e| panic!("T-10A {f:?}: {e}")),
                621.0,
                "T-10A {f:?}"
            );
            tokio::time::sleep(Duration::from_millis(5)).await;
        }

        let sim = spawn(P9710Sim::new(Box::new(|_| 1.2345e-7)), "m-p9710").await;
        let mut d = P9710::new(open(&sim, p9710::codec::PORT), "sim", t.clone());
        d.configure(true, 10.0).await.unwrap();
        for f in faults(b"+9.9999E-04;0\n") {
            sim.inject(f.clone());
            assert_eq!(
                d.read_current()
                    .await
                    .unwrap_or_else(|e| panic!("P-9710 {f:?}: {e}"))
                    .current_a,
                1.2345e-7,
                "P-9710 {f:?}"
            );
            tokio::time::sleep(Duration::from_millis(5)).await;
        }

        let sim = spawn(Keithley6485Sim::new(Box::new(|_| 1.25e-9)), "m-k6485").await;
        let mut d = Keithley6485::new(open(&sim, keithley6485::codec::PORT), "sim", t.clone());
        d.zero_correct_and_configure(0.1).await.unwrap();
        for f in faults(b"+9.999999E-04\n") {
            sim.inject(f.clone());
            assert_eq!(
                d.read_current()
                    .await
                    .unwrap_or_else(|e| panic!("6485 {f:?}: {e}"))
                    .current_a,
                1.25e-9,
                "6485 {f:?}"
            );
            tokio::time::sleep(Duration::from_millis(5)).await;
        }

        let axes = Arc::new(Mutex::new(vec![AxisState::new(1, 0, 200_000, 100_000.0)]));
        let sim = spawn(ZaberSim::new(axes), "m-zaber").await;
        let mut d = Zaber::new(open(&sim, zaber::codec::PORT), "sim", t.clone());
        d.poll_interval = Duration::from_millis(2);
        d.home(1, 1).await.unwrap();
        d.move_abs(1, 1, 4242).await.unwrap();
        d.wait_idle(1, 1).await.unwrap();
        for f in faults(b"@01 1 OK IDLE -- 7777\r\n") {
            sim.inject(f.clone());
            assert_eq!(
                d.position_steps(1, 1)
                    .await
                    .unwrap_or_else(|e| panic!("Zaber {f:?}: {e}")),
                4242,
                "Zaber {f:?}"
            );
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    })
    .await;
}
