//! The serial transport over real pseudo-terminals: bytes both ways, settings read back from
//! termios, a closed far end seen as a disconnect, recording written in the transcript format.

use std::time::Duration;

use gonio_drivers::transport::recording::SharedSink;
use gonio_drivers::transport::{
    Direction, FlowControl, Header, Parity, PortSettings, Recording, SerialTransport, Transcript,
    Transport, open_pty_pair,
};

const WAIT: Duration = Duration::from_secs(5);

async fn read_exact<T: Transport>(t: &mut T, n: usize) -> Vec<u8> {
    let mut out = Vec::new();
    let mut buf = [0u8; 64];
    while out.len() < n {
        let k = t
            .read_some(&mut buf, WAIT)
            .await
            .expect("bytes within the wait");
        assert!(k > 0, "port closed early");
        out.extend_from_slice(&buf[..k]);
    }
    out
}

fn seven_e_two() -> PortSettings {
    PortSettings {
        baud: 4800,
        data_bits: 7,
        parity: Parity::Even,
        stop_bits: 2,
        flow: FlowControl::None,
        rts: Some(true),
        dtr: Some(true),
    }
}

#[tokio::test]
async fn bytes_cross_a_pty_both_ways_and_settings_apply() {
    let mut master = open_pty_pair().unwrap();
    let mut port = SerialTransport::open(master.slave_path(), seven_e_two()).unwrap();
    // Linux ptys keep baud and stop bits but force CS8 without parity (drivers/tty/pty.c), so the
    // character size and parity are checked on the builder the port is opened with.
    let applied = port.applied_settings().unwrap();
    assert_eq!((applied.baud, applied.stop_bits), (4800, 2));
    let builder = seven_e_two().builder(master.slave_path()).unwrap();
    let expected = serialport::new(master.slave_path().to_string_lossy(), 4800)
        .data_bits(serialport::DataBits::Seven)
        .parity(serialport::Parity::Even)
        .stop_bits(serialport::StopBits::Two)
        .flow_control(serialport::FlowControl::None)
        .timeout(Duration::from_millis(100));
    assert_eq!(builder, expected);

    port.write_all(b"MES\r\n").await.unwrap();
    assert_eq!(read_exact(&mut master, 5).await, b"MES\r\n");
    master.write_all(b"OK00,CfPH125.35\r\n").await.unwrap();
    assert_eq!(read_exact(&mut port, 17).await, b"OK00,CfPH125.35\r\n");

    let mut buf = [0u8; 8];
    let e = port
        .read_some(&mut buf, Duration::from_millis(30))
        .await
        .unwrap_err();
    assert_eq!(e.kind(), std::io::ErrorKind::TimedOut);
}

#[tokio::test]
async fn closing_the_far_end_reads_as_a_disconnect() {
    let master = open_pty_pair().unwrap();
    let mut port =
        SerialTransport::open(master.slave_path(), PortSettings::eight_n_one(115_200)).unwrap();
    drop(master);
    let mut buf = [0u8; 8];
    let n = port.read_some(&mut buf, WAIT).await;
    assert!(
        matches!(n, Ok(0))
            || n.as_ref()
                .is_err_and(gonio_drivers::transport::is_disconnect),
        "{n:?}"
    );
}

#[tokio::test]
async fn recording_writes_the_transcript_format() {
    let mut master = open_pty_pair().unwrap();
    let port = SerialTransport::open(master.slave_path(), seven_e_two()).unwrap();
    let sink = SharedSink::default();
    let mut rec = Recording::new(
        port,
        &Header::new("LS-100", seven_e_two(), "pty test"),
        Box::new(sink.clone()),
    )
    .unwrap();
    rec.write_all(b"MDS,04\r\n").await.unwrap();
    assert_eq!(read_exact(&mut master, 8).await, b"MDS,04\r\n");
    master.write_all(b"OK00\r\n").await.unwrap();
    assert_eq!(read_exact(&mut rec, 6).await, b"OK00\r\n");

    let t = Transcript::parse(&sink.text()).unwrap();
    assert_eq!(t.header.device, "LS-100");
    assert_eq!(t.header.port, seven_e_two());
    assert_eq!(t.bytes(Direction::Tx), b"MDS,04\r\n");
    assert_eq!(t.bytes(Direction::Rx), b"OK00\r\n");
    let first_chunk = sink.text().lines().nth(1).unwrap().to_owned();
    assert!(
        first_chunk.starts_with(r#"{"t_ms":"#)
            && first_chunk.ends_with(r#""dir":"tx","data":"MDS,04\r\n"}"#),
        "{first_chunk}"
    );
}
