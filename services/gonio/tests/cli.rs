//! The `gonio` binary: exit codes, the JSON report against checkBSDF, and `convert` round trips.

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
