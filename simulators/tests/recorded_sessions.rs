//! Recorded serial sessions (tests/fixtures/serial/*.jsonl): one per device, recorded through the
//! `Recording` transport against the simulators and checked by hand against the manuals' example
//! exchanges. Each replays byte-exact through the same driver code; a driver that sends one byte
//! differently fails the replay.
//!
//! Re-record with `cargo test -p gonio-sim --test recorded_sessions -- --ignored record_fixtures`.

use std::io;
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
use gonio_drivers::transport::{
    Header, PortSettings, Recording, Replay, ReplayError, ReplayMode, SerialTransport, Transcript,
    Transport,
};
use gonio_drivers::zaber::{self, Zaber};
use gonio_sim::keithley6485::Keithley6485Sim;
use gonio_sim::ls100::Ls100Sim;
use gonio_sim::p9710::P9710Sim;
use gonio_sim::t10a::T10aSim;
use gonio_sim::zaber::{AxisState, ZaberSim};
use gonio_sim::{Fault, SimClock, SimPort};

const SPEED: f64 = 50.0;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/fixtures/serial")
        .join(name)
}

fn timing() -> ExchangeTiming {
    ExchangeTiming {
        reply_timeout: Duration::from_millis(500),
        quiet: Duration::from_millis(3),
        retries: 0,
        reopen_attempts: 0,
        reopen_backoff: Duration::ZERO,
    }
}

/// What a session read, compared between the recording run and every replay.
type Readings = Vec<String>;

async fn ls100_session<T: Transport>(t: T, mode: Mode) -> Result<(T, Readings), DeviceFault> {
    let mut m = Ls100::new(t, "fixture", timing());
    let mut out = Vec::new();
    m.set_mode(mode).await?;
    out.push(format!("{:.2}", m.measure_luminance_cd_m2().await?));
    out.push(format!("{:?}", m.read_displayed().await?.value));
    out.push(format!("{:?}", m.read_reference().await?));
    m.write_ccf(1.05).await?;
    out.push(format!("{:.3}", m.read_ccf().await?));
    out.push(format!(
        "{:?}",
        m.measure()
            .await
            .map(|_| ())
            .map_err(|e| matches!(e, DeviceFault::OverRange { .. }))
    ));
    Ok((m.into_transport(), out))
}

async fn ls100_absolute<T: Transport>(t: T) -> Result<(T, Readings), DeviceFault> {
    ls100_session(t, Mode::Absolute).await
}

async fn t10a_session<T: Transport>(t: T) -> Result<(T, Readings), DeviceFault> {
    let mut m = T10a::new(
        t,
        "fixture",
        T10aTiming {
            exchange: timing(),
            ..T10aTiming::SPEC.scaled(SPEED)
        },
    );
    m.enter_pc_mode().await?;
    let mut out = vec![format!("{}", m.illuminance_lx(0).await?)];
    for r in m.read_simultaneous(&[0, 1]).await? {
        out.push(format!("{} {:?} {:?}", r.head, r.illuminance_lx, r.status));
    }
    Ok((m.into_transport(), out))
}

async fn p9710_session<T: Transport>(t: T) -> Result<(T, Readings), DeviceFault> {
    let mut d = P9710::new(t, "fixture", timing());
    let mut out = vec![d.identify().await?];
    d.configure(true, 100.0).await?;
    out.push(format!("{:?}", d.read_current().await?));
    Ok((d.into_transport(), out))
}

async fn keithley_session<T: Transport>(t: T) -> Result<(T, Readings), DeviceFault> {
    let mut k = Keithley6485::new(t, "fixture", timing());
    let mut out = vec![k.identify().await?];
    k.zero_correct_and_configure(1.0).await?;
    out.push(format!("{:?}", k.read_current().await?));
    Ok((k.into_transport(), out))
}

async fn zaber_session<T: Transport>(t: T) -> Result<(T, Readings), DeviceFault> {
    let mut z = Zaber::new(t, "fixture", timing());
    z.poll_interval = Duration::from_millis(20);
    z.home(1, 1).await?;
    z.move_abs(1, 1, 10_000).await?;
    tokio::time::sleep(Duration::from_millis(50)).await;
    z.wait_idle(1, 1).await?;
    let out = vec![format!("{}", z.position_steps(1, 1).await?)];
    let rejected = z.move_abs(1, 1, 999_999).await.map_err(|e| e.to_string());
    Ok((
        z.into_transport(),
        [out, vec![format!("{rejected:?}")]].concat(),
    ))
}

fn expected(name: &str) -> Readings {
    let text = std::fs::read_to_string(fixture(&format!("{name}.readings")))
        .unwrap_or_else(|e| panic!("{name}.readings: {e}"));
    text.lines().map(str::to_owned).collect()
}

fn load(name: &str) -> Transcript {
    let text = std::fs::read_to_string(fixture(&format!("{name}.jsonl")))
        .unwrap_or_else(|e| panic!("{name}.jsonl: {e}"));
    Transcript::parse(&text).unwrap()
}

fn link(name: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!("gonio-record-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(format!("{name}-{}", N.fetch_add(1, Ordering::Relaxed)))
}

/// Flips one byte of the `nth` write: a driver that changed one byte of one command.
#[derive(Debug)]
struct OneByteOff<T> {
    inner: T,
    nth: usize,
    writes: usize,
}

impl<T: Transport> Transport for OneByteOff<T> {
    async fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        let mut b = bytes.to_vec();
        if self.writes == self.nth
            && let Some(x) = b.get_mut(bytes.len() / 2)
        {
            *x ^= 0x01;
        }
        self.writes += 1;
        self.inner.write_all(&b).await
    }
    async fn read_some(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        self.inner.read_some(buf, timeout).await
    }
    async fn discard_input(&mut self) -> io::Result<Vec<u8>> {
        self.inner.discard_input().await
    }
}

fn is_mismatch(e: &DeviceFault) -> bool {
    let DeviceFault::Io { source, .. } = e else {
        return false;
    };
    matches!(
        source
            .get_ref()
            .and_then(|s| s.downcast_ref::<ReplayError>()),
        Some(ReplayError::Mismatch { .. })
    )
}

macro_rules! replay_case {
    ($test:ident, $name:literal, $session:expr) => {
        #[tokio::test]
        async fn $test() {
            let transcript = load($name);
            let (replay, readings) = $session(Replay::new(&transcript, ReplayMode::Strict))
                .await
                .unwrap();
            replay.finish().unwrap();
            assert_eq!(readings, expected($name));
            // Every write of the session, changed by one byte, fails the replay.
            let writes = transcript
                .events
                .iter()
                .filter(|e| e.dir == gonio_drivers::transport::Direction::Tx)
                .count();
            for nth in 0..writes {
                let t = OneByteOff {
                    inner: Replay::new(&transcript, ReplayMode::Strict),
                    nth,
                    writes: 0,
                };
                let replay = match $session(t).await {
                    Ok((t, _)) => t.inner,
                    Err(e) => {
                        // The replay refused the write, and the driver reported it: failed, as it must.
                        assert!(is_mismatch(&e), "{} write {nth}: {e}", $name);
                        continue;
                    }
                };
                assert!(
                    matches!(replay.finish(), Err(ReplayError::Mismatch { .. })),
                    "{} write {nth} changed, yet the replay passed",
                    $name
                );
            }
        }
    };
}

replay_case!(ls100_fixture_replays_byte_exact, "ls100", ls100_absolute);
replay_case!(t10a_fixture_replays_byte_exact, "t10a", t10a_session);
replay_case!(p9710_fixture_replays_byte_exact, "p9710", p9710_session);
replay_case!(
    keithley6485_fixture_replays_byte_exact,
    "keithley6485",
    keithley_session
);
replay_case!(zaber_fixture_replays_byte_exact, "zaber", zaber_session);

#[tokio::test]
async fn a_driver_that_sends_mds_05_instead_of_04_fails_the_ls100_replay() {
    let replay = Replay::new(&load("ls100"), ReplayMode::Strict);
    let e = ls100_session(replay, Mode::Relative).await.unwrap_err();
    let DeviceFault::Io { source, .. } = e else {
        panic!("{e}")
    };
    let ReplayError::Mismatch {
        exchange,
        expected,
        found,
    } = source
        .get_ref()
        .and_then(|s| s.downcast_ref::<ReplayError>())
        .cloned()
        .unwrap()
    else {
        panic!()
    };
    assert_eq!(
        (exchange, expected.as_str(), found.as_str()),
        (0, "MDS,04\\r\\n", "MDS,05\\r\\n")
    );
}

#[tokio::test]
async fn fixtures_hold_the_manuals_example_exchanges() {
    let ls =
        String::from_utf8(load("ls100").bytes(gonio_drivers::transport::Direction::Rx)).unwrap();
    assert!(
        ls.contains("OK00,CfPH125.35\r\n")
            && ls.contains("OK00,c,748000\r\n")
            && ls.contains("ER10\r\n"),
        "{ls}"
    );
    let t = load("t10a");
    let rx = t.bytes(gonio_drivers::transport::Direction::Rx);
    let tx = t.bytes(gonio_drivers::transport::Direction::Tx);
    let has = |hay: &[u8], needle: &[u8]| hay.windows(needle.len()).any(|w| w == needle);
    assert!(
        has(&tx, b"\x0200541   \x0313\r\n")
            && has(&tx, b"\x0200100200\x0300\r\n")
            && has(&tx, b"\x0299551  0\x0302\r\n")
    );
    assert!(
        has(&rx, b"\x0200100 30+ 6214            \x031B\r\n")
            && has(&rx, b"\x020054    \x0302\r\n")
    );
    assert_eq!(t.header.port, t10a::codec::PORT);
    let p =
        String::from_utf8(load("p9710").bytes(gonio_drivers::transport::Direction::Rx)).unwrap();
    assert!(p.contains("+1.2345E-07;"), "{p}");
    let k = String::from_utf8(load("keithley6485").bytes(gonio_drivers::transport::Direction::Tx))
        .unwrap();
    assert!(
        k.contains("SYST:ZCH ON\rCURR:RANG 2e-9\rINIT\rSYST:ZCOR:ACQ\rSYST:ZCOR ON\r"),
        "{k}"
    );
    let z =
        String::from_utf8(load("zaber").bytes(gonio_drivers::transport::Direction::Tx)).unwrap();
    assert!(z.contains("move abs 10000:"), "{z}");
}

async fn record<D, S, F>(
    name: &str,
    device: D,
    settings: PortSettings,
    session: S,
    before: impl FnOnce(&SimPort),
) where
    D: gonio_sim::SimDevice,
    S: FnOnce(Recording<SerialTransport>) -> F,
    F: std::future::Future<Output = Result<(Recording<SerialTransport>, Readings), DeviceFault>>,
{
    let sim = SimPort::spawn(device, SimClock::new(SPEED), link(name))
        .await
        .unwrap();
    before(&sim);
    let port = SerialTransport::open(sim.path(), settings.clone()).unwrap();
    let file = std::fs::File::create(fixture(&format!("{name}.jsonl"))).unwrap();
    let header = Header::new(
        sim.model(),
        settings,
        "recorded against gonio-sim over a pty; checked by hand against the manual's examples",
    );
    let rec = Recording::new(port, &header, Box::new(file)).unwrap();
    let (_rec, readings) = session(rec).await.unwrap();
    std::fs::write(
        fixture(&format!("{name}.readings")),
        readings.join("\n") + "\n",
    )
    .unwrap();
}

#[tokio::test]
#[ignore = "writes tests/fixtures/serial; run by hand to re-record"]
async fn record_fixtures() {
    let mut ls = Ls100Sim::new(Box::new(|_| 125.35 * ls100::codec::CD_M2_PER_FOOTLAMBERT));
    ls.display_footlambert = true;
    // The fifth exchange is the over-range MES of the session (MDS, MES, DSR, CMR, CCW, CCR, MES).
    record("ls100", ls, ls100::codec::PORT, ls100_absolute, |sim| {
        for _ in 0..6 {
            sim.inject(Fault::Delay(Duration::ZERO));
        }
        sim.inject(Fault::OverRange);
    })
    .await;
    let t10 = T10aSim::new(&[0, 1], Box::new(|h, _| if h == 0 { 621.0 } else { 12.34 }));
    record("t10a", t10, t10a::codec::PORT, t10a_session, |_| {}).await;
    record(
        "p9710",
        P9710Sim::new(Box::new(|_| 1.2345e-7)),
        p9710::codec::PORT,
        p9710_session,
        |_| {},
    )
    .await;
    record(
        "keithley6485",
        Keithley6485Sim::new(Box::new(|_| 1.234567e-9)),
        keithley6485::codec::PORT,
        keithley_session,
        |_| {},
    )
    .await;
    let axes = Arc::new(Mutex::new(vec![AxisState::new(1, 0, 200_000, 1_000_000.0)]));
    record(
        "zaber",
        ZaberSim::new(axes),
        zaber::codec::PORT,
        zaber_session,
        |_| {},
    )
    .await;
}

#[tokio::test]
async fn fixtures_replay_in_timed_and_dialogue_modes() {
    // Timed: the replies come after their recorded gaps and the session reads the same values.
    let (replay, readings) = keithley_session(Replay::new(
        &load("keithley6485"),
        ReplayMode::Timed { speed: 1.0 },
    ))
    .await
    .unwrap();
    replay.finish().unwrap();
    assert_eq!(readings, expected("keithley6485"));

    // Dialogue: requests answered by lookup, in any order and as often as asked.
    let replay = Replay::new(&load("ls100"), ReplayMode::Dialogue);
    let mut m = Ls100::new(replay, "dialogue", timing());
    for _ in 0..3 {
        assert_eq!(m.read_reference().await.unwrap(), ('c', 748_000.0));
        assert_eq!(m.read_ccf().await.unwrap(), 1.05);
    }
    m.set_mode(Mode::Absolute).await.unwrap();
    assert!(
        matches!(
            m.set_mode(Mode::Relative).await,
            Err(DeviceFault::Io { .. })
        ),
        "MDS,05 was never recorded"
    );
}
