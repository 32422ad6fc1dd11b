//! The `gonio-sim` binary starts a lab and prints its port paths; a real driver opened on a printed
//! path talks to the simulated device.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

use gonio_drivers::ls100::{self, Ls100, codec::Mode};
use gonio_drivers::transport::SerialTransport;

/// Ends the lab we started, even when an assertion fails first.
struct Lab(std::process::Child);

impl Drop for Lab {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[tokio::test]
async fn the_printed_ports_answer_the_real_drivers() {
    let dir = std::env::temp_dir().join(format!("gonio-sim-bin-test-{}", std::process::id()));
    let mut child = Command::new(env!("CARGO_BIN_EXE_gonio-sim"))
        .args(["--speed", "100", "--dir"])
        .arg(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let _lab = Lab(child);
    let lines = tokio::task::spawn_blocking(move || {
        let mut out = Vec::new();
        for line in BufReader::new(stdout).lines() {
            let line = line.unwrap();
            let done = line.contains("Ctrl-C");
            out.push(line);
            if done {
                break;
            }
        }
        out
    });
    let lines = tokio::time::timeout(Duration::from_secs(30), lines)
        .await
        .expect("the lab starts")
        .unwrap();
    let luminance = lines
        .iter()
        .find(|l| l.trim_start().starts_with("luminance"))
        .unwrap_or_else(|| panic!("{lines:?}"));
    let path = luminance.split_whitespace().last().unwrap().to_owned();
    assert!(
        lines.iter().any(|l| l.contains("Zaber ASCII"))
            && lines.iter().any(|l| l.contains("T-10A"))
    );

    let timing = gonio_drivers::exchange::ExchangeTiming::new(Duration::from_secs(2));
    let mut meter = Ls100::new(
        SerialTransport::open(&path, ls100::codec::PORT).unwrap(),
        "bin",
        timing,
    );
    let result = tokio::time::timeout(Duration::from_secs(20), async {
        meter.set_mode(Mode::Absolute).await?;
        meter.measure_luminance_cd_m2().await
    })
    .await;
    let v = result.expect("bounded").unwrap();
    assert!((v - 15_000.0).abs() < 1.0, "the lamp's luminance: {v}");
}
