//! `gonio fit` and `gonio klems` as a user runs them, on scans of a virtual fabric.

use gonio_core::component::Component;
use gonio_core::xml::read_bsdf_xml;
use gonio_tests::{Radiance, close, fabric_scan_files};
use std::path::PathBuf;
use std::process::{Command, Output};

fn gonio(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gonio"))
        .args(args)
        .output()
        .expect("run gonio")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gonio-fit-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn fabric_files(dir: &std::path::Path) -> Vec<String> {
    fabric_scan_files(
        dir,
        &[Component::InteriorToExterior, Component::InteriorReflection],
    )
}

#[test]
fn fit_then_klems_writes_a_file_that_passes_qa() {
    let dir = scratch("pipeline");
    let files = fabric_files(&dir);
    let model = dir.join("fabric.gmod");
    let report = dir.join("fit.json");
    let mut args = vec!["fit"];
    args.extend(files.iter().map(String::as_str));
    args.extend([
        "-o",
        model.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ]);
    let out = gonio(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("symmetry Isotropic") && text.contains("held-out readings"),
        "{text}"
    );
    let reports: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(reports.as_array().unwrap().len(), 2);

    for basis in ["full", "quarter"] {
        let xml = dir.join(format!("fabric-{basis}.xml"));
        let out = gonio(&[
            "klems",
            model.to_str().unwrap(),
            "-o",
            xml.to_str().unwrap(),
            "--basis",
            basis,
            "--manufacturer",
            "Virtual Weavers",
        ]);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        let doc = read_bsdf_xml(&std::fs::read_to_string(&xml).unwrap()).unwrap();
        assert_eq!(
            doc.material.manufacturer.as_deref(),
            Some("Virtual Weavers")
        );
        assert!(doc.material.name.contains("roller-shade fabric"));
        assert_eq!(doc.blocks().count(), 2);
        let check = gonio(&["check", xml.to_str().unwrap()]);
        assert_eq!(
            check.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&check.stdout)
        );
        // Radiance reads the file with the same totals.
        if let Some(radiance) = Radiance::find() {
            let cb = radiance.checkbsdf(&xml);
            assert_eq!(cb["status"], 0);
            let json = gonio(&["check", "--json", xml.to_str().unwrap()]);
            let rep: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
            for c in rep[0]["report"]["components"].as_array().unwrap() {
                let label = if c["radiance_name"] == "tf" {
                    "Int->Ext Trans"
                } else {
                    "Interior Refl"
                };
                let ours = 100.0 * c["max_total"]["value"].as_f64().unwrap();
                let theirs = cb["components"][label]["max_total_pct"].as_f64().unwrap();
                assert!(
                    close(ours, theirs, 0.005, 0.05),
                    "{label}: {ours} vs {theirs}"
                );
            }
        }
    }
}

#[test]
fn fit_refuses_what_it_cannot_use_and_says_why() {
    let dir = scratch("refusals");
    let raw = dir.join("raw.txt");
    std::fs::write(
        &raw,
        "#format: theta phi [uA]\n#intheta 0\n#inphi 0\n10 0 1.5\n",
    )
    .unwrap();
    let out = gonio(&[
        "fit",
        raw.to_str().unwrap(),
        "-o",
        dir.join("m.gmod").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&out.stderr).contains("calibrate"));
    let files = fabric_files(&dir);
    let out = gonio(&[
        "fit",
        &files[0],
        "-o",
        dir.join("m.gmod").to_str().unwrap(),
        "--symmetry",
        "spherical",
    ]);
    assert_eq!(out.status.code(), Some(2), "a usage error");
    let not_model = dir.join("not.gmod");
    std::fs::write(&not_model, "hello").unwrap();
    let out = gonio(&[
        "klems",
        not_model.to_str().unwrap(),
        "-o",
        dir.join("x.xml").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a gonio model file"));
}

#[test]
fn klems_for_window_names_every_missing_field_and_derives_only_what_it_is_told() {
    use gonio_core::band::SpectralBand;
    use gonio_sim::virtual_sample::plan::{VirtualScan, scan_sample, write_pabopto_set};
    use gonio_sim::virtual_sample::{RollerShadeFabric, StarSymmetry};
    let dir = scratch("window");
    // The front side lit (tf and rf), by the photopic and by the radiometric detector.
    let fabric = RollerShadeFabric::with_star(StarSymmetry::Isotropic);
    let plan = VirtualScan::isotropic6(
        vec![Component::InteriorToExterior, Component::InteriorReflection],
        fabric.beam_fwhm_deg,
    );
    let mut files = Vec::new();
    for band in SpectralBand::DETECTOR {
        let set = scan_sample(&fabric, &plan.clone().in_band(band));
        let written = write_pabopto_set(
            &set,
            &dir.join(format!("scans-{band}")),
            gonio_core::pabopto::ValueFormat::Dsf,
        )
        .unwrap();
        let text = std::fs::read_to_string(&written[0]).unwrap();
        assert_eq!(
            text.contains("#band: Solar"),
            band == SpectralBand::Solar,
            "{text}"
        );
        files.extend(written.iter().map(|p| p.to_string_lossy().into_owned()));
    }
    let model = dir.join("fabric.gmod");
    let mut args = vec!["fit"];
    args.extend(files.iter().map(String::as_str));
    args.extend(["-o", model.to_str().unwrap()]);
    let out = gonio(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let xml = dir.join("window.xml");
    let klems = |extra: &[&str]| {
        let mut a = vec![
            "klems",
            model.to_str().unwrap(),
            "-o",
            xml.to_str().unwrap(),
            "--profile",
            "window",
        ];
        a.extend(extra);
        let o = gonio(&a);
        (
            o.status.code(),
            format!(
                "{}{}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            ),
        )
    };
    // Both sides accounted for (the statement), the Material empty: every field is named.
    let (code, text) = klems(&["--same-both-sides"]);
    assert_eq!(code, Some(3), "{text}");
    for want in [
        "Manufacturer",
        "--manufacturer",
        "ThermalConductivity",
        "--conductivity",
        "conductivity_w_per_mk",
        "TIR",
        "--tir",
        "EmissivityFront",
        "--emissivity-front",
        "DeviceType",
    ] {
        assert!(text.contains(want), "{want} not named: {text}");
    }
    let material = [
        "--manufacturer",
        "Virtual Weavers",
        "--device-type",
        "Woven shade",
        "--thickness-mm",
        "0.8",
        "--conductivity",
        "0.15",
        "--emissivity-front",
        "0.8",
        "--emissivity-back",
        "0.8",
        "--tir",
        "0.05",
        "--openness",
        "0.05",
    ];
    let (code, text) = klems(&material);
    assert_eq!(code, Some(3), "the back reflection is not made up: {text}");
    assert!(text.contains("--same-both-sides"), "{text}");
    let mut stated = material.to_vec();
    stated.push("--same-both-sides");
    let (code, text) = klems(&stated);
    assert_eq!(code, Some(0), "{text}");
    assert!(
        text.contains("Visible Transmission Front (tb) not measured: derived from Transmission Back (tf) by reciprocity")
            && text.contains("the sample stated to be the same on both sides"),
        "{text}"
    );
    if let (Some(schema), Some(wincalc)) =
        (gonio_tests::Schema::find(), gonio_tests::Wincalc::find())
    {
        schema.validate(&xml).unwrap();
        let window = wincalc.totals(&xml).unwrap();
        let doc = read_bsdf_xml(&std::fs::read_to_string(&xml).unwrap()).unwrap();
        let ours = gonio_tests::window_totals_of(&doc);
        assert!(
            close(ours.solar[0].t, window.solar[0].t, 0.005, 1e-6)
                && close(ours.photopic[1].r, window.photopic[1].r, 0.005, 1e-6),
            "gonio {ours:?}, WINDOW {window:?}"
        );
    }
}

/// `gonio --json CMD` answers with one JSON document on stdout and nothing else there, for every
/// offline command; its errors are a JSON line on stderr with the exit status.
#[test]
fn every_offline_command_answers_json_alone_on_stdout() {
    let dir = scratch("json");
    let files = fabric_files(&dir);
    let p = |name: &str| dir.join(name).display().to_string();
    let json = |args: &[&str]| -> serde_json::Value {
        let mut all = vec!["--json"];
        all.extend_from_slice(args);
        let out = gonio(&all);
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
            panic!(
                "{args:?}: stdout is not one JSON document ({e}):\n{}",
                String::from_utf8_lossy(&out.stdout)
            )
        })
    };
    let mut fit = vec!["fit"];
    fit.extend(files.iter().map(String::as_str));
    let (model, klems, tree) = (p("m.gmod"), p("k.xml"), p("t.xml"));
    fit.extend(["-o", &model]);
    let fitted = json(&fit);
    assert_eq!(
        fitted["components"].as_array().unwrap().len(),
        2,
        "{fitted}"
    );
    assert!(fitted["readings"].as_u64().unwrap() > 0, "{fitted}");
    let k = json(&["klems", &model, "-o", &klems, "--basis", "quarter"]);
    assert_eq!(k["qa"]["passed"], true, "{k}");
    assert_eq!(k["klems"].as_array().unwrap().len(), 2, "{k}");
    let t = json(&["ttree", &model, "-o", &tree, "-k", "4"]);
    assert!(t["file_bytes"].as_u64().unwrap() > 0, "{t}");
    assert_eq!(t["cell_totals"].as_array().unwrap().len(), 2, "{t}");
    let checked = json(&["check", &klems, &tree]);
    assert_eq!(checked.as_array().unwrap().len(), 2, "{checked}");
    let peaks = json(&["peaks", &tree, "--model", &model]);
    assert!(
        !peaks["incidences"].as_array().unwrap().is_empty(),
        "{peaks}"
    );
    let png = p("totals.png");
    let plot = json(&["plot", "totals", "--file", &klems, "-o", &png]);
    assert!(plot["width_px"].as_u64().unwrap() > 0, "{plot}");
    let key = json(&[
        "key",
        "generate",
        "--secret",
        &p("lab.key"),
        "--public",
        &p("lab.pub"),
    ]);
    assert!(!key["key_id"].as_str().unwrap().is_empty(), "{key}");
    let set = p("set.json");
    let converted = json(&["convert", &files[0], &files[1], "-o", &set]);
    assert_eq!(converted["scans"], 2, "{converted}");

    let missing = gonio(&["--json", "check", &p("absent.xml")]);
    assert_eq!(missing.status.code(), Some(3));
    let report: serde_json::Value = serde_json::from_slice(&missing.stdout).unwrap();
    assert!(report[0]["error"].as_str().is_some(), "{report}");
    let refused = gonio(&["--json", "klems", &p("absent.gmod"), "-o", &p("x.xml")]);
    assert_eq!(refused.status.code(), Some(3));
    assert!(refused.stdout.is_empty(), "nothing on stdout when it fails");
    let error: serde_json::Value = serde_json::from_slice(
        refused
            .stderr
            .split(|b| *b == b'\n')
            .rfind(|l| !l.is_empty())
            .unwrap(),
    )
    .unwrap();
    assert_eq!(error["exit_status"], 3, "{error}");
    assert!(
        error["error"].as_str().unwrap().contains("absent.gmod"),
        "{error}"
    );
}
