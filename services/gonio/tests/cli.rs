//! The `gonio` binary: exit codes, the JSON report against checkBSDF, `convert` round trips,
//! `calibrate` of raw detector currents and `fit`'s refusal of a scan that reads a corner.

use gonio_tests::{Radiance, close, fixtures_dir, xml_fixtures};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn gonio(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gonio"))
        .args(args)
        .output()
        .expect("run gonio")
}

fn fixture(name: &str) -> String {
    fixtures_dir()
        .join("xml")
        .join(name)
        .to_string_lossy()
        .into_owned()
}

fn scratch() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gonio-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn exit_codes_tell_passed_failed_and_unreadable_apart() {
    let ok = gonio(&["check", &fixture("klems_aniso_high.xml")]);
    assert_eq!(
        ok.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&ok.stdout)
    );
    assert!(String::from_utf8_lossy(&ok.stdout).contains("PASSED"));

    let failed = gonio(&[
        "check",
        &fixture("klems_aniso_high.xml"),
        &fixture("testBSDF.xml"),
    ]);
    assert_eq!(failed.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&failed.stdout).contains("EXCEEDS 1"));

    let html = scratch().join("saved-from-the-browser.xml");
    std::fs::write(&html, "<html><body>BSDF viewer</body></html>").unwrap();
    let unreadable = gonio(&[
        "check",
        &fixture("klems_aniso_high.xml"),
        html.to_str().unwrap(),
    ]);
    assert_eq!(unreadable.status.code(), Some(3));
    let out = String::from_utf8_lossy(&unreadable.stdout);
    assert!(
        out.contains("saved-from-the-browser.xml: could not read")
            && out.contains("not a WINDOW BSDF file"),
        "{out}"
    );

    let missing = gonio(&["check", "no-such-file.xml"]);
    assert_eq!(missing.status.code(), Some(3));
}

#[test]
fn the_json_report_matches_checkbsdf() {
    let files: Vec<String> = xml_fixtures()
        .iter()
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    let mut args = vec!["check", "--json"];
    args.extend(files.iter().map(String::as_str));
    let out = gonio(&args);
    assert_eq!(
        out.status.code(),
        Some(1),
        "some fixtures fail their checks"
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let results = report.as_array().unwrap();
    assert_eq!(results.len(), files.len());
    let Some(radiance) = Radiance::find() else {
        return;
    };
    for r in results {
        let file = Path::new(r["file"].as_str().unwrap());
        let cb = radiance.checkbsdf(file);
        let Some(components) = r["report"]["components"]
            .as_array()
            .filter(|c| !c.is_empty())
        else {
            assert_ne!(cb["status"], 0, "{}", file.display());
            continue;
        };
        for c in components.iter().filter(|c| c["band"] == "Visible") {
            let label = match c["radiance_name"].as_str().unwrap() {
                "rf" => "Interior Refl",
                "rb" => "Exterior Refl",
                "tf" => "Int->Ext Trans",
                _ => "Ext->Int Trans",
            };
            let ours = 100.0 * c["max_total"]["value"].as_f64().unwrap();
            let theirs = cb["components"][label]["max_total_pct"].as_f64().unwrap();
            assert!(
                close(ours, theirs, 0.005, 0.05),
                "{}: {label}: {ours} vs {theirs}",
                file.display()
            );
        }
    }
}

const SCAN: &str = "#sample_name \"virtual fabric\"
#format: theta phi DSF
#intheta 30
#inphi 0
#upphi 0
#sample_label front
150 180 1.25
150 0 0.01
120 -180 0.02
120 180 0.04
170 90 0.3
";

#[test]
fn convert_round_trips_pabopto_and_json() {
    let dir = scratch();
    let a = dir.join("scan-a.txt");
    let b = dir.join("scan-b.txt");
    std::fs::write(&a, SCAN).unwrap();
    std::fs::write(
        &b,
        SCAN.replace("#intheta 30", "#intheta 60").replace(
            "#sample_label front",
            "#sample_label front\n#front_integral 0.02",
        ),
    )
    .unwrap();
    let json = dir.join("set.json");
    let out = gonio(&[
        "convert",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "-o",
        json.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let set: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(set["sample_name"], "virtual fabric");
    assert_eq!(set["scans"].as_array().unwrap().len(), 2);
    let first = &set["scans"][0];
    assert_eq!(first["component"], "InteriorToExterior");
    assert_eq!(
        first["repairs"]["duplicates_merged"], 1,
        "120 -180 and 120 180 are one direction"
    );
    assert_eq!(first["points"].as_array().unwrap().len(), 4);

    for dsf in [false, true] {
        let folder = dir.join(format!("pabopto-{dsf}"));
        let mut args = vec![
            "convert",
            json.to_str().unwrap(),
            "-o",
            folder.to_str().unwrap(),
        ];
        if dsf {
            args.push("--dsf");
        }
        assert!(gonio(&args).status.success());
        let mut files: Vec<PathBuf> = std::fs::read_dir(&folder)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        files.sort();
        assert_eq!(files.len(), 2);
        let again = dir.join(format!("again-{dsf}.json"));
        let mut args: Vec<&str> = vec!["convert"];
        args.extend(files.iter().map(|f| f.to_str().unwrap()));
        args.extend(["-o", again.to_str().unwrap()]);
        assert!(gonio(&args).status.success());
        let set2: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&again).unwrap()).unwrap();
        if dsf {
            // DSF text loses the last bits of BSDF / cos; everything else is identical.
            assert_eq!(set2["scans"][1]["metadata"], set["scans"][1]["metadata"]);
            assert_eq!(set2["scans"].as_array().unwrap().len(), 2);
        } else {
            assert_eq!(set2, set, "pab-opto -> JSON -> pab-opto -> JSON is exact");
        }
    }
}

#[test]
fn convert_refuses_detector_current_and_says_what_to_do() {
    let dir = scratch();
    let raw = dir.join("raw-current.txt");
    std::fs::write(
        &raw,
        "#format: theta phi [uA]\n#intheta 0\n#inphi 0\n10 0 1.5\n",
    )
    .unwrap();
    let out = gonio(&[
        "convert",
        raw.to_str().unwrap(),
        "-o",
        dir.join("x.json").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(3));
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(
        msg.contains("raw-current.txt:1") && msg.contains("calibrate"),
        "{msg}"
    );
}

#[test]
fn calibrate_turns_raw_currents_into_the_bsdf_they_measured_and_names_the_calibration() {
    use gonio_core::component::Component;
    use gonio_sim::virtual_sample::plan::{VirtualScan, scan_sample};
    use gonio_sim::virtual_sample::{RollerShadeFabric, StarSymmetry};
    let dir = scratch().join("calibrate");
    std::fs::create_dir_all(&dir).unwrap();
    // What a serial goniophotometer exports: currents in microamperes, I = I_dark +
    // (I_beam - I_dark) x Omega x BSDF x |cos theta_out|.
    let (beam, dark, omega) = (12.5e-6, 3e-9, 2.4e-4);
    let fabric = RollerShadeFabric::with_star(StarSymmetry::Isotropic);
    let set = scan_sample(
        &fabric,
        &VirtualScan::isotropic6(vec![Component::InteriorToExterior], fabric.beam_fwhm_deg),
    );
    let scan = &set.scans[2];
    let mut raw = format!(
        "#sample_name \"raw export\"\n#format: theta phi [uA]\n#intheta {}\n#inphi {}\n#upphi 90\n",
        scan.theta_in_deg, scan.phi_in_deg
    );
    for p in &scan.points {
        let i =
            dark + (beam - dark) * omega * p.bsdf_per_sr * p.theta_out_deg.to_radians().cos().abs();
        raw.push_str(&format!(
            "{} {} {:.12e}\n",
            p.theta_out_deg,
            p.phi_out_deg,
            i * 1e6
        ));
    }
    let raw_path = dir.join("tf_030.txt");
    std::fs::write(&raw_path, raw).unwrap();
    let out_dir = dir.join("bsdf");
    let out = gonio(&[
        "calibrate",
        raw_path.to_str().unwrap(),
        "-o",
        out_dir.to_str().unwrap(),
        "--beam-current-a",
        &beam.to_string(),
        "--dark-current-a",
        &dark.to_string(),
        "--detector-solid-angle-sr",
        &omega.to_string(),
        "--name",
        "beam scan 2026-12-20",
        "--reference-relative-error",
        "2.5e-4",
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(out_dir.join("tf_030.txt")).unwrap();
    assert!(text.contains("#calibration beam scan 2026-12-20"), "{text}");
    assert!(text.contains("#reference_relative_error 2.5e-4"), "{text}");
    // The fit takes the reference's error into its estimate and says so.
    let model = dir.join("tf_030.model.json");
    let fitted = gonio(&[
        "fit",
        "-o",
        model.to_str().unwrap(),
        out_dir.join("tf_030.txt").to_str().unwrap(),
    ]);
    let said = String::from_utf8_lossy(&fitted.stdout);
    assert!(
        said.contains("beam reference: +/- 0.025 % of every reading"),
        "{said}{}",
        String::from_utf8_lossy(&fitted.stderr)
    );
    let back = gonio_core::pabopto::read_pabopto(&text, Path::new("tf_030.txt"))
        .unwrap()
        .scan;
    // Readings the scan took twice at one exit direction are averaged into one, as for any
    // pab-opto file; every calibrated value is the mean BSDF of its direction's readings.
    assert_eq!(
        back.points.len() + back.repairs.duplicates_merged + back.repairs.grazing_dsf_dropped,
        scan.points.len()
    );
    for a in &back.points {
        let same: Vec<f64> = scan
            .points
            .iter()
            .filter(|b| b.theta_out_deg == a.theta_out_deg && b.phi_out_deg == a.phi_out_deg)
            .map(|b| b.bsdf_per_sr)
            .collect();
        let mean = same.iter().sum::<f64>() / same.len() as f64;
        assert!(
            close(a.bsdf_per_sr, mean, 1e-9, 1e-12),
            "{} vs {mean}",
            a.bsdf_per_sr
        );
    }
    // The same numbers from a calibration scan's record, as `GET /v1/scans/{id}` gives it.
    let record = serde_json::json!({"id": 7, "kind": "calibration", "calibration": {
        "source": "calibration_scan", "calibration_scan_id": 7, "instrument_id": "gonio-lab",
        "band": "Visible", "beam_current_a": beam, "dark_current_a": dark,
        "detector_solid_angle_sr": omega, "beam_noise_relative": 1.5e-3,
        "reference_relative_error": 3e-4}});
    let record_path = dir.join("calibration-scan-7.json");
    std::fs::write(&record_path, record.to_string()).unwrap();
    let from_scan = dir.join("from-scan");
    let out = gonio(&[
        "calibrate",
        raw_path.to_str().unwrap(),
        "-o",
        from_scan.to_str().unwrap(),
        "--from-scan",
        record_path.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let again = std::fs::read_to_string(from_scan.join("tf_030.txt")).unwrap();
    assert!(
        again.contains("#calibration calibration scan 7 on gonio-lab"),
        "{again}"
    );
    let numbers = |t: &str| -> Vec<String> {
        t.lines()
            .filter(|l| !l.starts_with('#'))
            .map(str::to_string)
            .collect()
    };
    assert_eq!(numbers(&again), numbers(&text));
    // The beam's relative noise and its mean's error the calibration scan measured go along,
    // for the fit's error estimate to take as the instrument's.
    assert!(again.contains("#noise_relative 1.5e-3"), "{again}");
    assert!(again.contains("#reference_relative_error 3e-4"), "{again}");
    assert!(!text.contains("noise_relative"), "{text}");
    // A calibration that cannot be (the beam below the dark current) is refused.
    let bad = gonio(&[
        "calibrate",
        raw_path.to_str().unwrap(),
        "-o",
        out_dir.to_str().unwrap(),
        "--beam-current-a",
        "1e-12",
        "--dark-current-a",
        "1e-9",
        "--detector-solid-angle-sr",
        "2.4e-4",
        "--name",
        "x",
    ]);
    assert_ne!(bad.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("not above the dark current"));
}

/// A transmission scan of 91 readings within 3 degrees of the through direction, its values
/// scaled by 1e30 (a calibration off by that much): refused by name with its coverage and gap;
/// fitted when partial on purpose, with the total above 1 a measurement fault (exit 1) and the
/// table's totals in exponent form, not thirty digits.
#[test]
fn fit_refuses_a_scan_of_a_corner_and_flags_its_scale_when_it_is_partial_on_purpose() {
    let dir = scratch();
    let scan = dir.join("through-corner.dat");
    let mut text = String::from("#format: theta phi BSDF\n#intheta 0\n#inphi 0\n#upphi 90\n");
    for a in 0..7 {
        for b in 0..13 {
            let off = 0.5 * a as f64;
            let bsdf = 1e30 * (0.05 / std::f64::consts::PI + 50.0 * (-off * off / 2.0).exp());
            text.push_str(&format!("{} {} {bsdf:e}\n", 180.0 - off, 30 * b));
        }
    }
    std::fs::write(&scan, text).unwrap();
    let model = dir.join("through-corner.json");
    let (scan, model) = (scan.to_str().unwrap(), model.to_str().unwrap());

    let refused = gonio(&["fit", "-o", model, scan]);
    assert_eq!(refused.status.code(), Some(3));
    let why = String::from_utf8_lossy(&refused.stderr);
    assert!(
        why.contains("scan 0 (Int->Ext Trans (tf), 0 deg, 0 deg): its readings cover 1.6 %")
            && why.contains("the largest gap reaches 73 deg")
            && why.contains("fit it as partial (--partial)"),
        "{why}"
    );

    let partial = gonio(&["fit", "--partial", "-o", model, scan]);
    let out = String::from_utf8_lossy(&partial.stdout);
    assert_eq!(partial.status.code(), Some(1), "{out}");
    assert!(
        out.contains("measurement fault: the scan at 0.0 deg, 0.0 deg integrates to 9.2136e28")
            && out.contains("above 1: check the calibration"),
        "{out}"
    );
    let row = out
        .lines()
        .find(|l| l.trim_start().starts_with("0.00    0.00"))
        .expect("the scan's row");
    assert!(row.contains("e29") && row.len() < 120, "{row}");
}
