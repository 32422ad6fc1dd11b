//! `gonio scene` as a user runs it on the example profile: the sun summary, and scan plans
//! proposed from a spacing and from a fitted model of a virtual fabric, scored against the
//! fabric's exact totals.

use gonio_core::component::Component;
use gonio_core::geom::Direction;
use gonio_core::scene::Scene;
use gonio_service::plan::{PlanRequest, PlanSpec};
use gonio_sim::virtual_sample::truth::true_total;
use gonio_sim::virtual_sample::{RollerShadeFabric, StarSymmetry};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn gonio(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gonio"))
        .args(args)
        .output()
        .expect("run gonio")
}

fn ok(out: &Output) -> String {
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

fn example() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/scenes/south-office.toml")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gonio-scene-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn the_summary_and_a_spacing_plan_for_the_example_scene() {
    let scene = example();
    let text = ok(&gonio(&["scene", scene.to_str().unwrap()]));
    assert!(
        text.contains("scene: Berkeley office, south facade"),
        "{text}"
    );
    assert!(text.contains("exterior (back) side:"), "{text}");
    assert!(
        !text.contains("room (front) side"),
        "the sun never lights the room side"
    );

    let dir = scratch("spacing");
    let plan = dir.join("plan.json");
    let text = ok(&gonio(&[
        "scene",
        scene.to_str().unwrap(),
        "--propose-plan",
        "--spacing-deg",
        "15",
        "--out",
        plan.to_str().unwrap(),
    ]));
    assert!(
        text.contains("of 41 incident directions of the full plan"),
        "{text}"
    );
    let req: PlanRequest = serde_json::from_str(&std::fs::read_to_string(&plan).unwrap()).unwrap();
    let PlanSpec::Bsdf(b) = &req.plan else {
        panic!("a BSDF plan")
    };
    assert!(b.incident.len() < 41 && b.incident.len() > 10);
    assert!(
        b.incident.iter().all(|a| a.theta_deg > 90.0),
        "exterior side"
    );
    assert!(req.plan.validate("/plan").is_empty());
    let saved: f64 = text
        .split(" saved;")
        .next()
        .and_then(|s| s.rsplit('(').next())
        .and_then(|s| s.trim_end_matches('%').parse().ok())
        .unwrap_or_else(|| panic!("{text}"));
    assert!(saved > 20.0, "{text}");

    // Errors name the file and line.
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        std::fs::read_to_string(&scene)
            .unwrap()
            .replace("tilt_deg = 90", "tilt_deg = 190"),
    )
    .unwrap();
    let out = gonio(&["scene", bad.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml:16: tilt_deg = 190: expected 0..=180"),
        "{err}"
    );
    let out = gonio(&["scene", scene.to_str().unwrap(), "--propose-plan"]);
    assert!(!out.status.success());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_model_chooses_the_grid_and_its_error_estimate_holds_against_the_truth() {
    let dir = scratch("model");
    let files = gonio_tests::fabric_scan_files(
        &dir,
        &[Component::ExteriorToInterior, Component::ExteriorReflection],
    );
    let model = dir.join("fabric.gmod");
    let mut args = vec!["fit"];
    args.extend(files.iter().map(String::as_str));
    args.extend(["-o", model.to_str().unwrap()]);
    ok(&gonio(&args));

    let report = dir.join("proposal.json");
    let scene = example();
    let text = ok(&gonio(&[
        "scene",
        scene.to_str().unwrap(),
        "--propose-plan",
        "--model",
        model.to_str().unwrap(),
        "--max-error",
        "0.004",
        "--report",
        report.to_str().unwrap(),
    ]));
    assert!(text.contains("Isotropic sample"), "{text}");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let p = &r[0]["proposal"];
    assert_eq!(p["error_met"], true, "{text}");
    let est = p["estimated_error"].as_f64().unwrap();
    assert!(est <= 0.004);
    let rings: Vec<f64> = p["incident_deg"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| 180.0 - a[0].as_f64().unwrap())
        .collect();
    assert!(rings.len() < p["full_incident_deg"].as_array().unwrap().len());
    assert!(r[0]["estimate_s"].as_f64().unwrap() < r[0]["full_estimate_s"].as_f64().unwrap());

    // The plan's rings, measured exactly and interpolated linearly, against the exact totals
    // at the scene's sun directions: the true interpolation error stays within the target.
    let s = Scene::load(&scene).unwrap();
    let c = Component::ExteriorToInterior;
    // The fabric `fabric_scan_files` scans.
    let fabric = RollerShadeFabric::with_star(StarSymmetry::Isotropic);
    let total_at = |theta_n: f64| {
        true_total(
            &fabric,
            c,
            &Direction::from_angles_deg(180.0 - theta_n, 0.0).unwrap(),
        )
    };
    let mut sorted = rings.clone();
    sorted.sort_by(f64::total_cmp);
    let at_rings: Vec<f64> = sorted.iter().map(|t| total_at(*t)).collect();
    let mut worst: f64 = 0.0;
    for d in s.incident_directions(c).iter().step_by(25) {
        let tn = 180.0 - d.theta_deg();
        let Some(i) = sorted.windows(2).position(|w| w[0] <= tn && tn <= w[1]) else {
            continue;
        };
        let f = (tn - sorted[i]) / (sorted[i + 1] - sorted[i]);
        let interp = at_rings[i] + f * (at_rings[i + 1] - at_rings[i]);
        worst = worst.max((interp - total_at(tn)).abs());
    }
    assert!(
        worst > 0.0 && worst <= 0.004,
        "true interpolation error {worst}, estimate {est}"
    );
    println!("rings {sorted:?}: estimated {est:.5}, true {worst:.5}");
    let _ = std::fs::remove_dir_all(&dir);
}
