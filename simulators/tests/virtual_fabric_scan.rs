//! A scan of the analytic roller-shade fabric by the simulated goniophotometer, through the real
//! drivers over pseudo-terminals: reference, first pass over the sphere, peak refinement, and the
//! hemispherical totals against the truth.

use std::sync::Arc;
use std::time::Duration;

use gonio_drivers::exchange::ExchangeTiming;
use gonio_drivers::gonio::ScanEvent;
use gonio_drivers::gonio::scan::{Coverage, Pattern, Refinement, ScanPlan};
use gonio_sim::lab::{Lab, LabConfig, connect_goniophotometer, scan_and_compare};
use gonio_sim::sample::RollerShade;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_virtual_fabric_scans_to_its_true_hemispherical_totals() {
    let run = async {
        let dir = std::env::temp_dir().join(format!("gonio-lab-test-{}", std::process::id()));
        let sample = Arc::new(RollerShade::default());
        let config = LabConfig {
            speed: 1000.0,
            ..LabConfig::default()
        };
        let lab = Lab::start(&dir, config, sample.clone()).await.unwrap();
        let timing = ExchangeTiming {
            reply_timeout: Duration::from_millis(500),
            quiet: Duration::ZERO,
            retries: 2,
            reopen_attempts: 5,
            reopen_backoff: Duration::from_millis(10),
        };
        let mut gonio = connect_goniophotometer(&lab, timing).await.unwrap();
        let plan = ScanPlan {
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
            ScanEvent::Peaks { .. } => {}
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
