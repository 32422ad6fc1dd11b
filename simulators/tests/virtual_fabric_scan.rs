//! A scan of the analytic roller-shade fabric by the simulated goniophotometer, through the real
//! drivers over pseudo-terminals: reference, first pass over the sphere, peak refinement, and the
//! hemispherical totals against the truth.

use std::sync::Arc;
use std::time::Duration;

use gonio_core::geom::Direction;
use gonio_drivers::exchange::ExchangeTiming;
use gonio_drivers::gonio::ScanEvent;
use gonio_drivers::gonio::scan::{Coverage, Pattern, Refinement, ScanPlan};
use gonio_sim::lab::{
    Lab, LabConfig, SimGonio, connect_goniophotometer, connect_goniophotometer_any,
    scan_and_compare,
};
use gonio_sim::virtual_sample::RollerShadeFabric;
use gonio_sim::virtual_sample::truth::true_totals;

fn timing() -> ExchangeTiming {
    ExchangeTiming {
        reply_timeout: Duration::from_millis(500),
        quiet: Duration::ZERO,
        retries: 2,
        reopen_attempts: 5,
        reopen_backoff: Duration::from_millis(10),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_virtual_fabric_scans_to_its_true_hemispherical_totals() {
    let run = async {
        let dir = std::env::temp_dir().join(format!("gonio-lab-test-{}", std::process::id()));
        let sample = Arc::new(RollerShadeFabric::lab_default());
        let config = LabConfig {
            speed: 1000.0,
            ..LabConfig::default()
        };
        let lab = Lab::start(&dir, config, sample.clone()).await.unwrap();
        let mut gonio: SimGonio = connect_goniophotometer(&lab, timing()).await.unwrap();
        let plan = ScanPlan {
            adaptive: None,
            incident: vec![(0.0, 0.0), (40.0, 90.0)],
            coverage: Coverage::Sphere,
            step_deg: 10.0,
            refinement: Some(Refinement {
                pattern: Pattern::Square,
                step_deg: 0.5,
                radius_deg: 3.0,
                ..Refinement::default()
            }),
        };
        let mut progress = 0usize;
        let mut streamed = 0usize;
        let report = scan_and_compare(&mut gonio, &plan, sample.as_ref(), |e| match e {
            ScanEvent::Point(_) => streamed += 1,
            ScanEvent::Progress { .. } => progress += 1,
            ScanEvent::Peaks { .. } | ScanEvent::Estimate { .. } => {}
        })
        .await
        .unwrap();
        eprintln!("{report:#?}");
        assert_eq!(report.points, streamed);
        assert_eq!(progress, streamed, "progress after every point");
        for r in &report.incident {
            assert_eq!(r.peaks_deg.len(), 1, "one through peak: {r:?}");
            let (theta_out, _) = r.peaks_deg[0];
            assert!(
                (theta_out - (180.0 - r.theta_in_deg)).abs() < 1e-6,
                "the peak is the through direction: {r:?}"
            );
            let t_err = (r.transmission_measured - r.transmission_true).abs() / r.transmission_true;
            let r_err = (r.reflection_measured - r.reflection_true).abs() / r.reflection_true;
            assert!(
                t_err < 0.05,
                "transmission {} vs {}",
                r.transmission_measured,
                r.transmission_true
            );
            assert!(
                r_err < 0.03,
                "reflection {} vs {}",
                r.reflection_measured,
                r.reflection_true
            );
        }
        assert!(report.incident[1].transmission_true < report.incident[0].transmission_true);
    };
    tokio::time::timeout(Duration::from_secs(100), run)
        .await
        .expect("scan within its bound");
}

/// A lamp that dims by 20 % after the reference: the lamp monitor's ratio corrects the scan;
/// without the monitor the totals come out 20 % low.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_lamp_monitor_corrects_a_lamp_that_dimmed_after_the_reference() {
    let run = async {
        let dir =
            std::env::temp_dir().join(format!("gonio-lab-monitor-test-{}", std::process::id()));
        let sample = Arc::new(RollerShadeFabric::lab_default());
        let lab = Lab::start(
            &dir,
            LabConfig {
                speed: 1000.0,
                detector: gonio_sim::lab::DetectorKind::Keithley6485,
                ..LabConfig::default()
            },
            sample.clone(),
        )
        .await
        .unwrap();
        let mut gonio = connect_goniophotometer_any(&lab, timing()).await.unwrap();
        let refinement = Refinement {
            step_deg: 0.5,
            radius_deg: 2.0,
            ..Refinement::default()
        };
        let plan = ScanPlan {
            adaptive: None,
            incident: vec![(20.0, 0.0)],
            coverage: Coverage::Back,
            step_deg: 10.0,
            refinement: Some(refinement.clone()),
        };
        let truth = true_totals(
            sample.as_ref(),
            &Direction::from_angles_deg(20.0, 0.0).unwrap(),
        )
        .transmission;

        gonio.measure_reference().await.unwrap();
        lab.scene.set_lamp_output(0.8);
        let corrected = gonio.scan(&plan, |_| {}).await.unwrap()[0]
            .hemispherical_total(false, Some(&refinement));
        let monitor = gonio.monitor.take();
        let uncorrected = gonio.scan(&plan, |_| {}).await.unwrap()[0]
            .hemispherical_total(false, Some(&refinement));
        gonio.monitor = monitor;
        eprintln!("truth {truth}, with monitor {corrected}, without {uncorrected}");
        assert!(
            (corrected / truth - 1.0).abs() < 0.03,
            "with the monitor: {corrected} vs {truth}"
        );
        assert!(
            (uncorrected / truth - 0.8).abs() < 0.03,
            "without it the dimming shows: {uncorrected} vs {truth}"
        );
    };
    tokio::time::timeout(Duration::from_secs(100), run)
        .await
        .expect("scans within their bound");
}

/// Every reading of a scan is divided by the beam reference, so its noise is one scale error
/// of the whole scan: the reference is the mean of sixteen readings and states the mean's
/// standard error, a quarter of the lab's 1e-3.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_beam_reference_is_a_mean_and_states_its_standard_error() {
    let run = async {
        let dir =
            std::env::temp_dir().join(format!("gonio-lab-reference-test-{}", std::process::id()));
        let sample = Arc::new(RollerShadeFabric::lab_default());
        let config = LabConfig {
            speed: 1000.0,
            ..LabConfig::default()
        };
        let beam_a = config.beam_current_a;
        let lab = Lab::start(&dir, config, sample).await.unwrap();
        let mut gonio: SimGonio = connect_goniophotometer(&lab, timing()).await.unwrap();
        let mut each = Vec::new();
        for _ in 0..3 {
            let r = gonio.measure_reference().await.unwrap();
            eprintln!("{r:?}");
            assert_eq!(r.readings, 16);
            let error = r.relative_error.unwrap();
            assert!((1.2e-4..5e-4).contains(&error), "{r:?}");
            // The on-axis beam is the lab's beam current; the mean within four of its errors.
            assert!((r.current_a / beam_a - 1.0).abs() < 4.0 * error, "{r:?}");
            each.push(r.current_a);
        }
        // Each reference its own draw of the noise: not three copies of one.
        assert!(each[0] != each[1] && each[1] != each[2], "{each:?}");
    };
    tokio::time::timeout(Duration::from_secs(100), run)
        .await
        .expect("references within their bound");
}
