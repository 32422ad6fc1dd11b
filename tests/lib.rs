//! Helpers shared by gonio's end-to-end tests: where the fixtures are, scans of a virtual fabric
//! as pab-opto files, and the external oracles `scripts/install-oracles.sh` installs: Radiance
//! (the `pyradiance` wheel), WINDOW's engine (the `pywincalc` wheel) and xmllint with LBNL's
//! schema.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// `tests/fixtures` of the workspace.
pub fn fixtures_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures")
}

/// The public BSDF XML fixtures, sorted by name.
pub fn xml_fixtures() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(fixtures_dir().join("xml"))
        .expect("tests/fixtures/xml")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("xml")))
        .collect();
    v.sort();
    v
}

/// The isotropic-star roller-shade fabric scanned at six incidences (the scan engine's pattern)
/// for `components`, written as pab-opto files under `dir/scans`: what `gonio fit` reads.
pub fn fabric_scan_files(
    dir: &Path,
    components: &[gonio_core::component::Component],
) -> Vec<String> {
    use gonio_sim::virtual_sample::plan::{VirtualScan, scan_sample, write_pabopto_set};
    use gonio_sim::virtual_sample::{RollerShadeFabric, StarSymmetry};
    let fabric = RollerShadeFabric::with_star(StarSymmetry::Isotropic);
    let set = scan_sample(
        &fabric,
        &VirtualScan::isotropic6(components.to_vec(), fabric.beam_fwhm_deg),
    );
    write_pabopto_set(
        &set,
        &dir.join("scans"),
        gonio_core::pabopto::ValueFormat::Dsf,
    )
    .expect("write the scans")
    .iter()
    .map(|p| p.to_string_lossy().into_owned())
    .collect()
}

/// The measured WINDOW file 2011-SA1.XML (kept compressed, see fixtures/xml/SOURCES.md),
/// decompressed into `dir`.
pub fn window_reference_file(dir: &Path) -> PathBuf {
    let out = Command::new("gzip")
        .arg("-dc")
        .arg(fixtures_dir().join("xml/2011-SA1.XML.gz"))
        .output()
        .expect("run gzip");
    assert!(out.status.success(), "gzip -dc 2011-SA1.XML.gz failed");
    let path = dir.join("2011-SA1.XML");
    std::fs::write(&path, out.stdout).expect("write 2011-SA1.XML");
    path
}

/// With `GONIO_REQUIRE_ORACLE=1` (set by `.ci/run`) a missing oracle fails the test; otherwise
/// the comparison is skipped with a note.
fn missing_oracle<T>(what: &str) -> Option<T> {
    if std::env::var("GONIO_REQUIRE_ORACLE").is_ok_and(|v| v == "1") {
        panic!("{what} required but not found: run scripts/install-oracles.sh");
    }
    eprintln!(
        "note: {what} not installed; run scripts/install-oracles.sh. Skipping the comparison."
    );
    None
}

/// WINDOW's calculation engine, reached through `tests/oracle/wincalc.py`.
#[derive(Debug, Clone)]
pub struct Wincalc {
    python: String,
    script: PathBuf,
}

/// Direct-hemispherical T and R at normal incidence, as WINDOW reports them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowSide {
    pub t: f64,
    pub r: f64,
}

/// pywincalc's results for one file: (photopic, solar), each (front, back) in WINDOW's sides.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowTotals {
    pub photopic: [WindowSide; 2],
    pub solar: [WindowSide; 2],
}

/// The Python and the path of an oracle script in `tests/oracle/` when its `available` command
/// succeeds.
fn python_oracle(script: &str) -> Option<(String, PathBuf)> {
    let python = std::env::var("GONIO_PYTHON").unwrap_or_else(|_| "python3".into());
    let script = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("oracle")
        .join(script);
    Command::new(&python)
        .arg(&script)
        .arg("available")
        .status()
        .is_ok_and(|s| s.success())
        .then_some((python, script))
}

impl Wincalc {
    pub fn find() -> Option<Wincalc> {
        match python_oracle("wincalc.py") {
            Some((python, script)) => Some(Wincalc { python, script }),
            None => missing_oracle("WINDOW's engine (pywincalc)"),
        }
    }

    /// The engine's totals for `file` loaded as the one layer of a system; an error with the
    /// engine's message (or its crash) when it does not load the file.
    pub fn totals(&self, file: &Path) -> Result<WindowTotals, String> {
        let out = Command::new(&self.python)
            .arg(&self.script)
            .arg("totals")
            .arg(file)
            .output()
            .expect("run the WINDOW oracle");
        if !out.status.success() {
            return Err(format!(
                "pywincalc failed on {} ({}): {}",
                file.display(),
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("oracle JSON");
        let side = |m: &str, s: &str| WindowSide {
            t: v[m][s]["T"].as_f64().expect("T"),
            r: v[m][s]["R"].as_f64().expect("R"),
        };
        Ok(WindowTotals {
            photopic: [side("PHOTOPIC", "front"), side("PHOTOPIC", "back")],
            solar: [side("SOLAR", "front"), side("SOLAR", "back")],
        })
    }
}

/// The normal-incidence totals of a document's Klems tables, as WINDOW names them. WINDOW's
/// front is Radiance's back: front T is `tb`, front R `rb`.
pub fn window_totals_of(doc: &gonio_core::xml::BsdfDocument) -> WindowTotals {
    use gonio_core::band::SpectralBand;
    use gonio_core::component::Component;
    let total = |band: SpectralBand, c: Component| match doc.block(band.name(), c).map(|b| &b.data)
    {
        Some(gonio_core::xml::ScatteringData::Klems(m)) => {
            m.hemispherical_total(gonio_core::klems::PatchIndex(0))
        }
        _ => panic!("no {band} {c} Klems table"),
    };
    let sides = |band| {
        [
            WindowSide {
                t: total(band, Component::ExteriorToInterior),
                r: total(band, Component::ExteriorReflection),
            },
            WindowSide {
                t: total(band, Component::InteriorToExterior),
                r: total(band, Component::InteriorReflection),
            },
        ]
    };
    WindowTotals {
        photopic: sides(SpectralBand::Visible),
        solar: sides(SpectralBand::Solar),
    }
}

/// xmllint against LBNL's schema (fixtures/xml/BSDF-v1.7.7.xsd).
#[derive(Debug, Clone)]
pub struct Schema {
    xsd: PathBuf,
}

impl Schema {
    pub fn find() -> Option<Schema> {
        let ok = Command::new("xmllint")
            .arg("--version")
            .output()
            .map(|o| o.status.success())
            .unwrap_or(false);
        if ok {
            Some(Schema {
                xsd: fixtures_dir().join("xml/BSDF-v1.7.7.xsd"),
            })
        } else {
            missing_oracle("xmllint (libxml2-utils)")
        }
    }

    /// `xmllint --noout --schema BSDF-v1.7.7.xsd FILE`: Ok, or xmllint's complaints.
    pub fn validate(&self, file: &Path) -> Result<(), String> {
        let out = Command::new("xmllint")
            .arg("--noout")
            .arg("--schema")
            .arg(&self.xsd)
            .arg(file)
            .output()
            .expect("run xmllint");
        if out.status.success() {
            Ok(())
        } else {
            Err(String::from_utf8_lossy(&out.stderr).into_owned())
        }
    }
}

/// Radiance's BSDF library and checkBSDF, reached through `tests/oracle/radiance.py`.
#[derive(Debug, Clone)]
pub struct Radiance {
    python: String,
    script: PathBuf,
}

impl Radiance {
    /// The oracle, or `None` (with a note on stderr) when the wheel is missing. With
    /// `GONIO_REQUIRE_ORACLE=1` (set by `.ci/run`) a missing oracle fails the test instead.
    pub fn find() -> Option<Radiance> {
        match python_oracle("radiance.py") {
            Some((python, script)) => Some(Radiance { python, script }),
            None => missing_oracle("the Radiance oracle (pyradiance)"),
        }
    }

    /// checkBSDF's table as JSON: `components.<label>.max_total_pct`, `reciprocity`, `status`.
    pub fn checkbsdf(&self, file: &Path) -> serde_json::Value {
        let out = Command::new(&self.python)
            .arg(&self.script)
            .arg("checkbsdf")
            .arg(file)
            .output()
            .expect("run the oracle");
        assert!(
            out.status.success(),
            "oracle failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).expect("oracle JSON")
    }

    /// Radiance's directional-hemispherical totals: for (theta, phi, reflection?) queries.
    pub fn totals(&self, file: &Path, queries: &[(f64, f64, bool)]) -> Vec<f64> {
        let input: String = queries
            .iter()
            .map(|(t, p, r)| format!("{t} {p} {}\n", if *r { "R" } else { "T" }))
            .collect();
        self.numbers("totals", file, &input)
    }

    /// What Radiance's renderer passes straight through an aBSDF material made from `file`, for
    /// a view from the front side at each (theta, phi): the through component aBSDF extracts, 0
    /// where it extracts none (rtrace, `-ab 0`, a glow of radiance 1 behind the sample).
    pub fn through(&self, file: &Path, views: &[(f64, f64)]) -> Vec<f64> {
        let input: String = views.iter().map(|(t, p)| format!("{t} {p}\n")).collect();
        self.numbers("through", file, &input)
    }

    /// Runs the oracle's `command` on `file` with `input` on stdin; one number per output line.
    fn numbers(&self, command: &str, file: &Path, input: &str) -> Vec<f64> {
        let mut child = Command::new(&self.python)
            .arg(&self.script)
            .arg(command)
            .arg(file)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("run the oracle");
        child
            .stdin
            .take()
            .unwrap()
            .write_all(input.as_bytes())
            .unwrap();
        let out = child.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "oracle failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout)
            .unwrap()
            .lines()
            .map(|l| l.trim().parse().expect("a number"))
            .collect()
    }
}

/// |a - b| <= rel * max(|a|, |b|) + abs.
pub fn close(a: f64, b: f64, rel: f64, abs: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()) + abs
}
