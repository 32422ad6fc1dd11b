//! Each driver against strict replays of the manuals' own exchanges, and against every fault the
//! replay can inject: the driver reports the typed fault, recovers where it can (flush and repeat
//! an idempotent query, reopen after a disconnect), never waits past its timeout and never returns
//! a value from a stale or garbled reply.

use std::time::{Duration, Instant};

use gonio_drivers::DeviceFault;
use gonio_drivers::exchange::ExchangeTiming;
use gonio_drivers::keithley6485::Keithley6485;
use gonio_drivers::ls100::Ls100;
use gonio_drivers::ls100::codec::{Mode, Value};
use gonio_drivers::p9710::P9710;
use gonio_drivers::t10a::T10a;
use gonio_drivers::t10a::driver::T10aTiming;
use gonio_drivers::transport::{
    Direction, Event, Header, PortSettings, Replay, ReplayFault, ReplayMode, Transcript,
};
use gonio_drivers::zaber::{Zaber, codec};

fn script(pairs: &[(&[u8], &[u8])]) -> Transcript {
    let mut events = Vec::new();
    for (i, (tx, rx)) in pairs.iter().enumerate() {
        let t = i as u64 * 10;
        events.push(Event {
            t_ms: t,
            dir: Direction::Tx,
            bytes: tx.to_vec(),
        });
        if !rx.is_empty() {
            events.push(Event {
                t_ms: t + 5,
                dir: Direction::Rx,
                bytes: rx.to_vec(),
            });
        }
    }
    Transcript {
        header: Header::new("script", PortSettings::eight_n_one(9600), ""),
        events,
    }
}

fn timing() -> ExchangeTiming {
    ExchangeTiming {
        reply_timeout: Duration::from_millis(200),
        quiet: Duration::from_millis(1),
        retries: 2,
        reopen_attempts: 3,
        reopen_backoff: Duration::from_millis(1),
    }
}

fn strict(pairs: &[(&[u8], &[u8])], faults: Vec<ReplayFault>) -> Replay {
    Replay::new(&script(pairs), ReplayMode::Strict).with_faults(faults)
}

const LS_SESSION: &[(&[u8], &[u8])] = &[
    (b"MDS,04\r\n", b"OK00\r\n"),
    (b"MES\r\n", b"OK00,CfPH125.35\r\n"),
];

#[tokio::test]
async fn ls100_manual_session_replays_strictly() {
    let mut m = Ls100::new(strict(LS_SESSION, vec![]), "replay", timing());
    m.set_mode(Mode::Absolute).await.unwrap();
    let v = m.measure_luminance_cd_m2().await.unwrap();
    assert!((v - 429.48).abs() < 0.01);
    m.into_transport().finish().unwrap();
}

#[tokio::test]
async fn ls100_reference_ccf_and_errors() {
    let pairs: &[(&[u8], &[u8])] = &[
        (b"CMR\r\n", b"OK00,c,748000\r\n"),
        (b"CCW,1.050\r\n", b"OK00\r\n"),
        (b"DSR\r\n", b"OK00,P% H 83.02\r\n"),
        (b"MES\r\n", b"ER10\r\n"),
        (b"CLE\r\n", b"ER30\r\n"),
    ];
    let mut m = Ls100::new(strict(pairs, vec![]), "replay", timing());
    assert_eq!(m.read_reference().await.unwrap(), ('c', 748_000.0));
    m.write_ccf(1.05).await.unwrap();
    assert_eq!(
        m.read_displayed().await.unwrap().value,
        Value::Relative { percent: 83.02 }
    );
    assert!(matches!(
        m.measure().await,
        Err(DeviceFault::OverRange { .. })
    ));
    let e = m.clear().await.unwrap_err();
    assert!(
        matches!(&e, DeviceFault::Device { code, .. } if code.code == "ER30"),
        "{e}"
    );
    m.into_transport().finish().unwrap();
}

#[tokio::test]
async fn lost_and_damaged_replies_are_retried_for_queries_and_never_returned() {
    for fault in [
        ReplayFault::NoReply { exchange: 1 },
        ReplayFault::Garble {
            exchange: 1,
            at_byte: 12,
        },
        ReplayFault::Truncate {
            exchange: 1,
            keep: 9,
        },
        ReplayFault::Disconnect { exchange: 1 },
    ] {
        let mut m = Ls100::new(strict(LS_SESSION, vec![fault.clone()]), "replay", timing());
        m.set_mode(Mode::Absolute).await.unwrap();
        let v = m.measure_luminance_cd_m2().await.unwrap();
        assert!((v - 429.48).abs() < 0.01, "{fault:?}: {v}");
        let replay = m.into_transport();
        replay.finish().unwrap();
        assert_eq!(
            replay.reopens(),
            usize::from(matches!(fault, ReplayFault::Disconnect { .. }))
        );
    }
}

#[tokio::test]
async fn each_fault_is_typed_when_retries_run_out() {
    let mut t = timing();
    t.retries = 0;
    type Check = fn(&DeviceFault) -> bool;
    let cases: Vec<(ReplayFault, Check)> = vec![
        (
            ReplayFault::Garble {
                exchange: 0,
                at_byte: 12,
            },
            |f| matches!(f, DeviceFault::Protocol { .. }),
        ),
        (
            ReplayFault::Truncate {
                exchange: 0,
                keep: 9,
            },
            |f| matches!(f, DeviceFault::Protocol { .. }),
        ),
        (ReplayFault::Disconnect { exchange: 0 }, |f| {
            matches!(f, DeviceFault::Disconnected { .. })
        }),
    ];
    for (fault, is_expected) in cases {
        let pairs: &[(&[u8], &[u8])] = &[(b"MES\r\n", b"OK00,CfPH125.35\r\n")];
        let mut m = Ls100::new(strict(pairs, vec![fault.clone()]), "replay", t.clone());
        let e = m.measure().await.unwrap_err();
        assert!(is_expected(&e), "{fault:?}: {e}");
    }
}

#[tokio::test]
async fn a_silent_meter_is_reported_as_out_of_remote_mode() {
    // Only MES is answered... never: the meter ignores both MES and the DSR probe.
    let pairs: &[(&[u8], &[u8])] = &[(b"MES\r\n", b""), (b"DSR\r\n", b"")];
    let mut t = timing();
    t.retries = 0;
    let mut m = Ls100::new(strict(pairs, vec![]), "replay", t);
    assert!(matches!(
        m.measure().await,
        Err(DeviceFault::NotRemote { .. })
    ));
}

#[tokio::test]
async fn stale_input_is_flushed_before_the_request() {
    let stale = ReplayFault::StaleBefore {
        exchange: 1,
        bytes: b"OK00,CcPH999.99\r\n".to_vec(),
    };
    let mut m = Ls100::new(strict(LS_SESSION, vec![stale]), "replay", timing());
    m.set_mode(Mode::Absolute).await.unwrap();
    let v = m.measure_luminance_cd_m2().await.unwrap();
    assert!((v - 429.48).abs() < 0.01, "took the stale value: {v}");
    m.into_transport().finish().unwrap();
}

#[tokio::test]
async fn a_late_reply_times_out_within_the_deadline() {
    let pairs: &[(&[u8], &[u8])] = &[(b"DSR\r\n", b"OK00,CfPH125.35\r\n")];
    let replay = Replay::new(&script(pairs), ReplayMode::Timed { speed: 1.0 }).with_faults([
        ReplayFault::Delay {
            exchange: 0,
            by: Duration::from_secs(30),
        },
    ]);
    let mut t = timing();
    t.retries = 0;
    t.reply_timeout = Duration::from_millis(100);
    let mut m = Ls100::new(replay, "replay", t);
    let start = Instant::now();
    let e = m.read_displayed().await.unwrap_err();
    assert!(matches!(e, DeviceFault::Timeout { .. }), "{e}");
    assert!(
        start.elapsed() < Duration::from_secs(10),
        "waited past the deadline: {:?}",
        start.elapsed()
    );
}

#[tokio::test]
async fn split_replies_decode_the_same() {
    let mut m = Ls100::new(
        strict(LS_SESSION, vec![ReplayFault::Split { chunk: 1 }]),
        "replay",
        timing(),
    );
    m.set_mode(Mode::Absolute).await.unwrap();
    assert!(m.measure().await.is_ok());
}

fn t10a_timing() -> T10aTiming {
    T10aTiming {
        exchange: timing(),
        ..T10aTiming::SPEC.scaled(1000.0)
    }
}

#[tokio::test]
async fn t10a_pc_mode_settling_and_spec_reading() {
    let read0: &[u8] = b"\x0200100200\x0300\r\n";
    let r621: &[u8] = b"\x0200100 30+ 6214            \x031B\r\n";
    let pairs: &[(&[u8], &[u8])] = &[
        (b"\x0200541   \x0313\r\n", b"\x020054    \x0302\r\n"),
        (read0, r621),
        (read0, r621),
    ];
    let mut m = T10a::new(strict(pairs, vec![]), "replay", t10a_timing());
    m.enter_pc_mode().await.unwrap();
    // The first read after setting conditions is discarded (it was measured under the old ones).
    assert_eq!(m.illuminance_lx(0).await.unwrap(), 621.0);
    m.into_transport().finish().unwrap();
}

#[tokio::test]
async fn t10a_stale_range_change_over_range_and_battery() {
    let read0: &[u8] = b"\x0200100200\x0300\r\n";
    let frame = |status: &[u8; 4], block: &[u8; 6]| {
        let mut data = [b' '; 18];
        data[..6].copy_from_slice(block);
        gonio_drivers::t10a::codec::frame(0, 10, status, Some(&data))
    };
    let r3 = frame(b"0 30", b"+ 6214");
    let r4 = frame(b"0 40", b"+ 6215");
    let over = frame(b"0550", b"+99995");
    let low = frame(b"0 41", b"+ 6215");
    let pairs: Vec<(&[u8], &[u8])> = vec![
        (read0, &r3),
        (read0, &r3),
        (read0, &r4),
        (read0, &r4),
        (read0, &over),
        (read0, &low),
    ];
    let mut m = T10a::new(strict(&pairs, vec![]), "replay", t10a_timing());
    assert_eq!(m.illuminance_lx(0).await.unwrap(), 621.0);
    // Range 3 -> 4: the first value on the new range is stale; the next one counts.
    assert_eq!(m.illuminance_lx(0).await.unwrap(), 6210.0);
    assert!(matches!(
        m.illuminance_lx(0).await,
        Err(DeviceFault::OverRange { .. })
    ));
    assert!(
        matches!(m.illuminance_lx(0).await, Err(DeviceFault::Device { .. })),
        "battery low is not a value"
    );
    m.into_transport().finish().unwrap();
}

#[tokio::test]
async fn t10a_bad_bcc_reply_is_retried_and_replies_from_other_heads_are_skipped() {
    let read1: &[u8] = b"\x0201100200\x0301\r\n";
    let mut data = [b' '; 18];
    data[..6].copy_from_slice(b"+ 1234");
    let good = gonio_drivers::t10a::codec::frame(1, 10, b"0 30", Some(&data));
    let other_head = gonio_drivers::t10a::codec::frame(2, 10, b"0 30", Some(&data));
    let mixed = [other_head.clone(), good.clone()].concat();
    let pairs: Vec<(&[u8], &[u8])> = vec![(read1, &good), (read1, &mixed)];
    let mut m = T10a::new(
        strict(
            &pairs,
            vec![ReplayFault::Garble {
                exchange: 1,
                at_byte: 12,
            }],
        ),
        "replay",
        t10a_timing(),
    );
    assert_eq!(m.illuminance_lx(1).await.unwrap(), 123.0);
    m.into_transport().finish().unwrap();
}

#[tokio::test]
async fn t10a_simultaneous_read_uses_the_hold_broadcast() {
    let hold: &[u8] = b"\x0299551  0\x0302\r\n";
    let run: &[u8] = b"\x0299550  0\x0303\r\n";
    let mut data = [b' '; 18];
    data[..6].copy_from_slice(b"+ 6214");
    let h0 = gonio_drivers::t10a::codec::frame(0, 10, b"1 30", Some(&data));
    let h1 = gonio_drivers::t10a::codec::frame(1, 10, b"1 30", Some(&data));
    let q0 = gonio_drivers::t10a::codec::encode(&gonio_drivers::t10a::codec::Request::Read {
        head: 0,
        conditions: gonio_drivers::t10a::codec::Conditions {
            hold: true,
            ..gonio_drivers::t10a::codec::Conditions::RUN_AUTO
        },
    });
    let q1 = gonio_drivers::t10a::codec::encode(&gonio_drivers::t10a::codec::Request::Read {
        head: 1,
        conditions: gonio_drivers::t10a::codec::Conditions {
            hold: true,
            ..gonio_drivers::t10a::codec::Conditions::RUN_AUTO
        },
    });
    assert_eq!(q0, b"\x0200101200\x0301\r\n");
    let pairs: Vec<(&[u8], &[u8])> = vec![
        (hold, b""),
        (&q0, &h0),
        (&q0, &h0),
        (&q1, &h1),
        (&q1, &h1),
        (run, b""),
    ];
    let mut m = T10a::new(strict(&pairs, vec![]), "replay", t10a_timing());
    let r = m.read_simultaneous(&[0, 1]).await.unwrap();
    assert_eq!(
        r.iter()
            .map(|r| (r.head, r.illuminance_lx, r.status.hold))
            .collect::<Vec<_>>(),
        vec![(0, Some(621.0), true), (1, Some(621.0), true)]
    );
    m.into_transport().finish().unwrap();
}

#[tokio::test]
async fn p9710_manual_session_and_overload() {
    let pairs: &[(&[u8], &[u8])] = &[
        (b"SB1SN1000\n", b"\n"),
        (b"MA;GR\n", b"+1.2345E-07;4\n"),
        (b"MA;GR\n", b"?16\n"),
        (b"MA;GR\n", b"?32\n"),
        (b"SR9\n", b""),
    ];
    let mut d = P9710::new(strict(&pairs[..4], vec![]), "replay", timing());
    d.configure(true, 100.0).await.unwrap();
    let r = d.read_current().await.unwrap();
    assert_eq!(r.current_a, 1.2345e-7);
    assert!((r.range_full_scale_a.unwrap() - 2e-7).abs() < 1e-18);
    assert!(matches!(
        d.read_current().await,
        Err(DeviceFault::OverRange { .. })
    ));
    assert!(matches!(
        d.read_current().await,
        Err(DeviceFault::UnderRange { .. })
    ));
    assert!(
        matches!(d.set_range(9).await, Err(DeviceFault::Limit { .. })),
        "checked before anything is sent"
    );
    d.into_transport().finish().unwrap();
}

#[tokio::test]
async fn keithley_zero_correction_session_reading_and_overflow() {
    let pairs: &[(&[u8], &[u8])] = &[
        (b"SYST:ZCH ON\r", b""),
        (b"CURR:RANG 2e-9\r", b""),
        (b"INIT\r", b""),
        (b"SYST:ZCOR:ACQ\r", b""),
        (b"SYST:ZCOR ON\r", b""),
        (b"CURR:RANG:AUTO ON\r", b""),
        (b"CURR:NPLC 1\r", b""),
        (b"FORM:ELEM READ\r", b""),
        (b"SYST:ZCH OFF\r", b""),
        (b"SYST:ERR?\r", b"0,\"No error\"\n"),
        (b"READ?\r", b"+1.234567E-09\n"),
        (b"READ?\r", b"+9.9E37\n"),
        (b"CURR:NPLC 99\r", b""),
        (b"SYST:ERR?\r", b"-222,\"Parameter data out of range\"\n"),
        (b"READ?\r", b"-3.00000E-14\n"),
        (b"CURR:RANG 2e-7\r", b""),
        (b"SYST:ERR?\r", b"0,\"No error\"\n"),
        (b"READ?\r", b"+1.234567E-09\n"),
    ];
    let mut k = Keithley6485::new(
        strict(pairs, vec![ReplayFault::NoReply { exchange: 10 }]),
        "replay",
        timing(),
    );
    k.zero_correct_and_configure(1.0).await.unwrap();
    let r = k.read_current().await.unwrap();
    assert_eq!(
        r.current_a, 1.234567e-9,
        "READ? repeated after the lost reply"
    );
    // Under autorange the meter does not say its range: 1.23 nA is on the 2 nA range, where
    // 5 1/2 digits are steps of 10 fA.
    assert_eq!((r.range_full_scale_a, r.resolution_a), (None, Some(1e-14)));
    assert!(matches!(
        k.read_current().await,
        Err(DeviceFault::OverRange { .. })
    ));
    let e = k
        .set(&[gonio_drivers::keithley6485::codec::Command::Nplc(99.0)])
        .await
        .unwrap_err();
    assert!(
        matches!(&e, DeviceFault::Device { code, .. } if code.code.starts_with("-222")),
        "{e}"
    );
    // The refused NPLC leaves the range as it was; a fixed range gives its own resolution.
    let dark = k.read_current().await.unwrap();
    assert_eq!(dark.resolution_a, Some(1e-14), "{dark:?}");
    k.set(&[gonio_drivers::keithley6485::codec::Command::Range(2e-7)])
        .await
        .unwrap();
    let r = k.read_current().await.unwrap();
    assert_eq!(
        (r.current_a, r.range_full_scale_a),
        (1.234567e-9, Some(2e-7))
    );
    assert!((r.resolution_a.unwrap() - 1e-12).abs() < 1e-24, "{r:?}");
    k.into_transport().finish().unwrap();
}

fn zcmd(id: u8, text: &str) -> Vec<u8> {
    codec::encode(&codec::Command {
        id: Some(id),
        checksum: true,
        ..codec::Command::new(1, 1, text)
    })
}

fn zreply(id: Option<u8>, ok: bool, busy: bool, data: &str) -> Vec<u8> {
    let r = codec::Reply {
        kind: codec::Kind::Reply,
        device: 1,
        axis: 1,
        id,
        accepted: ok,
        busy,
        warning: "--".into(),
        data: data.into(),
    };
    codec::encode_reply(&r, true)
}

#[tokio::test]
async fn zaber_move_poll_position_and_rejection() {
    let poll_idle = [
        b"!01 1 IDLE --\r\n".to_vec(),
        zreply(Some(2), true, false, "0"),
    ]
    .concat();
    let owned = [
        (zcmd(0, "move abs 10000"), zreply(Some(0), true, true, "0")),
        (zcmd(1, ""), zreply(Some(1), true, true, "0")),
        (zcmd(2, ""), poll_idle),
        (zcmd(3, "get pos"), zreply(Some(3), true, false, "10000")),
        (
            zcmd(4, "move rel 99999999"),
            zreply(Some(4), false, false, "BADDATA"),
        ),
    ];
    assert_eq!(owned[0].0, b"/1 1 0 move abs 10000:F0\n");
    let pairs: Vec<(&[u8], &[u8])> = owned
        .iter()
        .map(|(a, b)| (a.as_slice(), b.as_slice()))
        .collect();
    let mut z = Zaber::new(strict(&pairs, vec![]), "replay", timing());
    z.poll_interval = Duration::from_millis(1);
    z.move_abs(1, 1, 10_000).await.unwrap();
    z.wait_idle(1, 1).await.unwrap();
    assert_eq!(z.position_steps(1, 1).await.unwrap(), 10_000);
    let e = z.move_rel(1, 1, 99_999_999).await.unwrap_err();
    assert!(
        matches!(&e, DeviceFault::Device { code, .. } if code.code == "RJ -- BADDATA"),
        "{e}"
    );
    z.into_transport().finish().unwrap();
}

#[tokio::test]
async fn zaber_late_reply_with_an_old_id_is_skipped() {
    let reply = [
        zreply(Some(7), true, false, "5"),
        zreply(Some(0), true, false, "42"),
    ]
    .concat();
    let tx = zcmd(0, "get pos");
    let pairs: &[(&[u8], &[u8])] = &[(&tx, &reply)];
    let mut z = Zaber::new(strict(pairs, vec![]), "replay", timing());
    assert_eq!(z.position_steps(1, 1).await.unwrap(), 42);
}

mod chunking {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(32))]
        /// However the device's bytes are cut into chunks, the drivers read the same values.
        #[test]
        fn every_chunking_of_the_replies_reads_the_same(chunk in 1usize..40) {
            let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
            rt.block_on(async {
                let mut m = Ls100::new(strict(LS_SESSION, vec![ReplayFault::Split { chunk }]), "replay", timing());
                m.set_mode(Mode::Absolute).await.unwrap();
                let v = m.measure_luminance_cd_m2().await.unwrap();
                assert!((v - 429.48).abs() < 0.01);
                m.into_transport().finish().unwrap();

                let tx = zcmd(0, "get pos");
                let rx = [b"!01 1 IDLE --\r\n".to_vec(), zreply(Some(0), true, false, "42")].concat();
                let pairs: &[(&[u8], &[u8])] = &[(&tx, &rx)];
                let mut z = Zaber::new(strict(pairs, vec![ReplayFault::Split { chunk }]), "replay", timing());
                assert_eq!(z.position_steps(1, 1).await.unwrap(), 42);

                let read0: &[u8] = b"\x0200100200\x0300\r\n";
                let r621: &[u8] = b"\x0200100 30+ 6214            \x031B\r\n";
                let pairs: &[(&[u8], &[u8])] = &[(read0, r621), (read0, r621)];
                let mut t = T10a::new(strict(pairs, vec![ReplayFault::Split { chunk }]), "replay", t10a_timing());
                assert_eq!(t.illuminance_lx(0).await.unwrap(), 621.0);
            });
        }
    }
}
