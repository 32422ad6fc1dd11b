//! `gonio-sim`: starts a whole simulated lab on pseudo-terminals and prints the port paths, so the
//! real drivers (or any other program) can be pointed at it. With `--scan` it also scans the
//! virtual fabric through the real drivers and prints points, time and hemispherical totals
//! against the truth, then exits.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use clap::{Parser, ValueEnum};
use gonio_drivers::exchange::ExchangeTiming;
use gonio_drivers::gonio::scan::{Coverage, Pattern, Refinement, ScanPlan};
use gonio_sim::lab::{DetectorKind, Lab, LabConfig, connect_goniophotometer_any, scan_and_compare};
use gonio_sim::virtual_sample::RollerShadeFabric;

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Detector {
    P9710,
    Keithley6485,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum PatternArg {
    Square,
    Spiral,
}

#[derive(Debug, Parser)]
#[command(version, about = "A simulated goniophotometer lab on pseudo-terminals")]
struct Args {
    /// Directory for the port links (default: a fresh one in the temp directory).
    #[arg(long)]
    dir: Option<PathBuf>,
    /// Sim time runs this many times faster than the wall clock.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    #[arg(long, value_enum, default_value_t = Detector::P9710)]
    detector: Detector,
    /// Seed of the detector noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[arg(long, default_value_t = 1.0)]
    beam_fwhm_deg: f64,
    /// Scan the virtual fabric through the real drivers, print the result and exit.
    #[arg(long)]
    scan: bool,
    /// Incident directions for --scan, as theta,phi pairs in degrees separated by `;`.
    #[arg(long, default_value = "0,0;40,90")]
    incident: String,
    /// First-pass step for --scan, degrees.
    #[arg(long, default_value_t = 10.0)]
    step_deg: f64,
    #[arg(long, default_value_t = 0.5)]
    refine_step_deg: f64,
    #[arg(long, default_value_t = 3.0)]
    refine_radius_deg: f64,
    #[arg(long, value_enum, default_value_t = PatternArg::Square)]
    pattern: PatternArg,
}

fn parse_incident(s: &str) -> anyhow::Result<Vec<(f64, f64)>> {
    s.split(';')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            let (t, f) = p
                .split_once(',')
                .with_context(|| format!("incident {p:?}: expected theta,phi"))?;
            Ok((
                t.trim()
                    .parse()
                    .with_context(|| format!("theta in {p:?}"))?,
                f.trim().parse().with_context(|| format!("phi in {p:?}"))?,
            ))
        })
        .collect()
}

#[tokio::main]
async fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    match run(Args::parse()).await {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gonio-sim: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

async fn run(args: Args) -> anyhow::Result<()> {
    let dir = args
        .dir
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join(format!("gonio-sim-{}", std::process::id())));
    let detector = match args.detector {
        Detector::P9710 => DetectorKind::P9710,
        Detector::Keithley6485 => DetectorKind::Keithley6485,
    };
    let config = LabConfig {
        speed: args.speed,
        detector,
        seed: args.seed,
        beam_fwhm_deg: args.beam_fwhm_deg,
        ..LabConfig::default()
    };
    let sample = Arc::new(RollerShadeFabric {
        beam_fwhm_deg: args.beam_fwhm_deg,
        ..RollerShadeFabric::lab_default()
    });
    let lab = Lab::start(&dir, config, sample.clone())
        .await
        .with_context(|| format!("starting the lab in {}", dir.display()))?;
    println!(
        "simulated lab in {} (sim speed x{})",
        lab.dir.display(),
        args.speed
    );
    for (role, model, path) in lab.ports() {
        println!("  {role:<13} {model:<14} {}", path.display());
    }
    println!(
        "  zaber devices: 1 sample tilt, 2 sample rotation, 3 detector azimuth, 4 detector elevation (deg x {}), 5 sample slide (mm x {})",
        lab.config.steps_per_deg, lab.config.steps_per_mm
    );
    println!(
        "  detector solid angle {:.4e} sr, unobstructed beam {:.3e} A, noise seed {}",
        lab.config.detector_solid_angle_sr(),
        lab.config.beam_current_a,
        args.seed
    );
    if !args.scan {
        println!("press Ctrl-C to stop");
        tokio::signal::ctrl_c()
            .await
            .context("waiting for Ctrl-C")?;
        return Ok(());
    }
    let timing = ExchangeTiming {
        reply_timeout: Duration::from_millis(1000),
        quiet: Duration::ZERO,
        retries: 2,
        reopen_attempts: 5,
        reopen_backoff: Duration::from_millis(20),
    };
    let mut gonio = connect_goniophotometer_any(&lab, timing)
        .await
        .context("connecting the drivers")?;
    let plan = ScanPlan {
        adaptive: None,
        incident: parse_incident(&args.incident)?,
        coverage: Coverage::Sphere,
        step_deg: args.step_deg,
        refinement: Some(Refinement {
            pattern: match args.pattern {
                PatternArg::Square => Pattern::Square,
                PatternArg::Spiral => Pattern::Spiral,
            },
            step_deg: args.refine_step_deg,
            radius_deg: args.refine_radius_deg,
            ..Refinement::default()
        }),
    };
    let report = scan_and_compare(&mut gonio, &plan, sample.as_ref(), |_| {})
        .await
        .context("scanning")?;
    println!(
        "scan: {} points in {:.2} s (wall; sim speed x{})",
        report.points,
        report.elapsed.as_secs_f64(),
        args.speed
    );
    println!(
        "{:>8} {:>8} {:>7} {:>9} {:>9} {:>8} {:>9} {:>9} {:>8}  peaks (theta_out, phi_out)",
        "theta_in", "phi_in", "points", "T meas", "T true", "T err", "R meas", "R true", "R err"
    );
    for r in &report.incident {
        let err = |m: f64, t: f64| 100.0 * (m - t) / t;
        println!(
            "{:>8.1} {:>8.1} {:>7} {:>9.5} {:>9.5} {:>7.2}% {:>9.5} {:>9.5} {:>7.2}%  {:?}",
            r.theta_in_deg,
            r.phi_in_deg,
            r.points,
            r.transmission_measured,
            r.transmission_true,
            err(r.transmission_measured, r.transmission_true),
            r.reflection_measured,
            r.reflection_true,
            err(r.reflection_measured, r.reflection_true),
            r.peaks_deg
        );
    }
    Ok(())
}
