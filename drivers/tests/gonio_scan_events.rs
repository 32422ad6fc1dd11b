//! The scan engine's behaviour pinned down: a goniophotometer on in-memory axes and a detector
//! that reads a fixed function of the four axis positions runs three plans (sphere with a square
//! refinement, back hemisphere with a spiral, front hemisphere without refinement); every reading
//! (axis positions, the point it streamed, progress), every peak event and every incident
//! direction's summary is compared with `fixtures/gonio_scan_events.txt`.
//!
//! Re-record with `cargo test -p gonio-drivers --test gonio_scan_events -- --ignored record_fixture`.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use gonio_drivers::fault::{DeviceFault, DeviceName};
use gonio_drivers::gonio::kinematics::Kinematics;
use gonio_drivers::gonio::scan::{Coverage, Pattern, Refinement, ScanPlan};
use gonio_drivers::gonio::{Axes, GonioOptions, Goniophotometer, ScanEvent};
use gonio_drivers::instrument::{Detector, MotionAxis, Photometer};
use gonio_drivers::photocurrent::CurrentReading;

#[derive(Debug, Clone, Default)]
struct Axis(Arc<Mutex<f64>>);

impl Axis {
    fn get(&self) -> f64 {
        *self.0.lock().unwrap()
    }
}

impl MotionAxis for Axis {
    async fn start_move(&self, target: f64) -> Result<(), DeviceFault> {
        *self.0.lock().unwrap() = target;
        Ok(())
    }
    async fn wait(&self) -> Result<(), DeviceFault> {
        Ok(())
    }
    async fn position(&self) -> Result<f64, DeviceFault> {
        Ok(self.get())
    }
    async fn home(&self) -> Result<(), DeviceFault> {
        self.start_move(0.0).await
    }
}

/// Reads a smooth background with a narrow peak where the detector looks along the beam, and
/// reports over range in one band of azimuth; logs the axis positions of every reading.
#[derive(Debug)]
struct FnDetector {
    axes: [Axis; 4],
    log: Arc<Mutex<Vec<String>>>,
}

impl Detector for FnDetector {
    async fn read_current(&mut self) -> Result<CurrentReading, DeviceFault> {
        let [tilt, rot, az, el] = self.axes.each_ref().map(Axis::get);
        self.log
            .lock()
            .unwrap()
            .push(format!("read {tilt:.15e} {rot:.15e} {az:.15e} {el:.15e}"));
        if (100.0..104.0).contains(&az) {
            return Err(DeviceFault::OverRange {
                device: DeviceName("fn".into()),
                command: "read".into(),
            });
        }
        let (a, e, t) = (az.to_radians(), el.to_radians(), tilt.to_radians());
        let current_a = 1e-6
            * (0.02
                + 0.01 * a.cos().powi(2) * (1.0 + 0.3 * t.sin())
                + 0.004 * (e + rot.to_radians()).sin().abs()
                + (-((el + 90.0) / 0.8).powi(2)).exp());
        Ok(CurrentReading {
            current_a,
            range_full_scale_a: Some(2e-6),
            resolution_a: None,
        })
    }
}

#[derive(Debug)]
struct Lamp;

impl Photometer for Lamp {
    async fn illuminance_lx(&mut self) -> Result<f64, DeviceFault> {
        Ok(1000.0)
    }
}

fn plans() -> Vec<ScanPlan> {
    vec![
        ScanPlan {
            adaptive: None,
            incident: vec![(0.0, 0.0), (35.0, 120.0)],
            coverage: Coverage::Sphere,
            step_deg: 30.0,
            refinement: Some(Refinement {
                pattern: Pattern::Square,
                step_deg: 1.0,
                radius_deg: 2.0,
                min_over_median: 5.0,
                ..Refinement::default()
            }),
        },
        ScanPlan {
            adaptive: None,
            incident: vec![(50.0, 300.0)],
            coverage: Coverage::Back,
            step_deg: 20.0,
            refinement: Some(Refinement {
                pattern: Pattern::Spiral,
                step_deg: 1.0,
                radius_deg: 2.5,
                min_over_median: 5.0,
                ..Refinement::default()
            }),
        },
        ScanPlan {
            adaptive: None,
            incident: vec![(160.0, 45.0)],
            coverage: Coverage::Front,
            step_deg: 25.0,
            refinement: None,
        },
    ]
}

/// The event log of the three plans, one line per reading, peak event and incident direction.
async fn events() -> String {
    let (mut g, log) = instrument().await;
    for (k, plan) in plans().iter().enumerate() {
        log.lock().unwrap().push(format!("plan {k}"));
        let results = g
            .scan(plan, |e| {
                let line = match e {
                    ScanEvent::Point(p) => format!(
                        "point {} {:.15e} {:.15e} {:.15e} {:.15e} {:.15e} {:.15e} {:.15e} {:.15e} {:.15e} {:.15e} {:?}",
                        p.incident_index,
                        p.theta_in_deg,
                        p.phi_in_deg,
                        p.theta_out_deg,
                        p.phi_out_deg,
                        p.exit[0],
                        p.exit[1],
                        p.exit[2],
                        p.current_a,
                        p.bsdf_per_sr,
                        p.solid_angle_sr,
                        p.peak
                    ),
                    ScanEvent::Peaks {
                        incident_index,
                        peaks_deg,
                    } => format!(
                        "peaks {incident_index} {}",
                        peaks_deg
                            .iter()
                            .map(|(t, p)| format!("{t:.15e} {p:.15e}"))
                            .collect::<Vec<_>>()
                            .join(" ")
                    ),
                    ScanEvent::Progress {
                        incident_index,
                        done,
                        planned,
                    } => format!("progress {incident_index} {done} {planned}"),
                    ScanEvent::Estimate {
                        incident_index,
                        estimated_error,
                        points,
                    } => format!("estimate {incident_index} {estimated_error:.15e} {points}"),
                };
                log.lock().unwrap().push(line);
            })
            .await
            .unwrap();
        for r in &results {
            let refinement = plan.refinement.as_ref();
            log.lock().unwrap().push(format!(
                "result {:.15e} {:.15e} points {} peaks {} unreachable {} unmeasured {} out_of_range {} grazing {} front {:.15e} back {:.15e}",
                r.theta_in_deg,
                r.phi_in_deg,
                r.points.len(),
                r.peaks.len(),
                r.unreachable,
                r.unmeasured.len(),
                r.out_of_range,
                r.grazing,
                r.hemispherical_total(true, refinement),
                r.hemispherical_total(false, refinement),
            ));
        }
    }
    let lines = log.lock().unwrap().join("\n");
    lines + "\n"
}

fn fixture() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/gonio_scan_events.txt")
}

/// Same words, numbers within 1e-9 relative (1e-12 absolute).
fn same(want: &str, got: &str) -> Result<(), String> {
    let (w, g): (Vec<&str>, Vec<&str>) = (want.lines().collect(), got.lines().collect());
    if w.len() != g.len() {
        return Err(format!("{} lines recorded, {} now", w.len(), g.len()));
    }
    for (n, (a, b)) in w.iter().zip(&g).enumerate() {
        let (ta, tb): (Vec<&str>, Vec<&str>) = (
            a.split_whitespace().collect(),
            b.split_whitespace().collect(),
        );
        let ok = ta.len() == tb.len()
            && ta.iter().zip(&tb).all(|(x, y)| {
                x == y
                    || matches!((x.parse::<f64>(), y.parse::<f64>()), (Ok(x), Ok(y))
                        if (x - y).abs() <= 1e-12 + 1e-9 * x.abs().max(y.abs()))
            });
        if !ok {
            return Err(format!("line {}:\n  recorded {a}\n  now      {b}", n + 1));
        }
    }
    Ok(())
}

#[tokio::test]
async fn the_engine_reads_the_recorded_points_in_the_recorded_order() {
    let want = std::fs::read_to_string(fixture()).expect("the recorded fixture");
    let got = events().await;
    if let Err(e) = same(&want, &got) {
        panic!("the scan engine's events changed: {e}");
    }
}

#[tokio::test]
#[ignore = "re-records the fixture"]
async fn record_fixture() {
    std::fs::create_dir_all(fixture().parent().unwrap()).unwrap();
    std::fs::write(fixture(), events().await).unwrap();
}

/// A goniophotometer on in-memory axes and the function detector, homed and referenced, with
/// the log of its readings (the reference's first).
async fn instrument() -> (
    Goniophotometer<Axis, FnDetector, Lamp>,
    Arc<Mutex<Vec<String>>>,
) {
    let axes: [Axis; 4] = Default::default();
    let log = Arc::new(Mutex::new(Vec::new()));
    let detector = FnDetector {
        axes: axes.clone(),
        log: Arc::clone(&log),
    };
    let [tilt, rot, az, el] = axes;
    let mut g = Goniophotometer::new(
        Kinematics::default(),
        Axes {
            sample_tilt: tilt,
            sample_rotation: rot,
            detector_azimuth: az,
            detector_elevation: el,
            sample_slide: None,
        },
        detector,
        Some(Lamp),
        GonioOptions {
            settle: Duration::ZERO,
            detector_solid_angle_sr: 2.4e-4,
            dark_current_a: 0.0,
            reference_readings: GonioOptions::REFERENCE_READINGS,
        },
    );
    g.home().await.unwrap();
    let r = g.measure_reference().await.unwrap();
    log.lock()
        .unwrap()
        .push(format!("reference {:.15e}", r.current_a));
    (g, log)
}

#[tokio::test]
async fn an_adaptive_plan_reads_where_it_is_steered_until_its_target_or_its_budget() {
    use gonio_drivers::gonio::kinematics::from_angles_deg;
    use gonio_drivers::gonio::scan::{Adaptive, Steering, first_pass_samples};
    let plan = |target: f64, max_points: usize| ScanPlan {
        incident: vec![(30.0, 0.0)],
        coverage: Coverage::Front,
        step_deg: 30.0,
        refinement: None,
        adaptive: Some(Adaptive {
            target_error: target,
            max_points,
            batch: 4,
        }),
    };
    let first = first_pass_samples(&plan(0.0, 0), from_angles_deg(30.0, 0.0)).len();
    // Steering that halves its estimate each time and asks for four exits at theta 40,
    // turning 10 degrees a call.
    let steering = |calls: &mut usize, seen: &mut Vec<usize>, readings: usize| {
        seen.push(readings);
        *calls += 1;
        let k = *calls as f64;
        Steering {
            estimated_error: 1.0 / 2f64.powi(*calls as i32 - 1),
            exits: (0..4)
                .map(|j| from_angles_deg(40.0, 10.0 * k + 90.0 * j as f64))
                .collect(),
        }
    };
    let (mut g, log) = instrument().await;
    let (mut calls, mut seen) = (0, Vec::new());
    let mut steer = |_, r: &[_], _, _: &[_]| steering(&mut calls, &mut seen, r.len());
    let mut estimates = Vec::new();
    let results = g
        .scan_steered(&plan(0.3, 1000), Some(&mut steer), &[], |e| {
            if let ScanEvent::Estimate {
                estimated_error,
                points,
                ..
            } = e
            {
                estimates.push((estimated_error, points));
            }
        })
        .await
        .unwrap();
    // 1, 0.5, 0.25: two batches read, the third estimate meets 0.3.
    let read = results[0].points.len();
    assert_eq!(seen.len(), 3);
    assert_eq!(estimates.len(), 3);
    assert_eq!(
        estimates.iter().map(|e| e.0).collect::<Vec<_>>(),
        [1.0, 0.5, 0.25]
    );
    assert_eq!(read, estimates[2].1);
    assert_eq!(estimates[1].1, estimates[0].1 + 4);
    assert!(read <= first + 8);

    // A budget of two points past the first pass: the batch is cut to what is left.
    let (mut calls, mut seen) = (0, Vec::new());
    let mut steer = |_, r: &[_], _, _: &[_]| steering(&mut calls, &mut seen, r.len());
    let budget = first + 2;
    let results = g
        .scan_steered(&plan(0.0, budget), Some(&mut steer), &[], |_| {})
        .await
        .unwrap();
    let taken = results[0].points.len() + results[0].unreachable + results[0].grazing;
    assert!(taken <= budget, "{taken} > {budget}");

    // The first run's readings given back: nothing is read again, the same points result.
    let replay: Vec<_> = {
        let (mut calls, mut seen) = (0, Vec::new());
        let mut steer = |_, r: &[_], _, _: &[_]| steering(&mut calls, &mut seen, r.len());
        let r = g
            .scan_steered(&plan(0.3, 1000), Some(&mut steer), &[], |_| {})
            .await
            .unwrap();
        r[0].points
            .iter()
            .map(|p| (p.exit, p.bsdf_per_sr))
            .collect()
    };
    let before = log.lock().unwrap().len();
    let (mut calls, mut seen) = (0, Vec::new());
    let mut steer = |_, r: &[_], _, _: &[_]| steering(&mut calls, &mut seen, r.len());
    let again = g
        .scan_steered(&plan(0.3, 1000), Some(&mut steer), &replay, |_| {})
        .await
        .unwrap();
    let reads = log.lock().unwrap()[before..]
        .iter()
        .filter(|l| l.starts_with("read "))
        .count();
    assert_eq!(reads, 0, "every point was replayed");
    let got: Vec<_> = again[0]
        .points
        .iter()
        .map(|p| (p.exit, p.bsdf_per_sr))
        .collect();
    assert_eq!(got, replay);
}
