//! `gonio token create|list|revoke`, `gonio serve` and
//! `gonio scan submit|list|watch|pause|resume|abort` as a user runs them: real processes over
//! loopback.

use crate::support::*;
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Output, Stdio};

struct Server(Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn gonio(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_gonio"));
    c.args(args).env("GONIO_LOG", "warn");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run gonio")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn the_scan_client_submits_watches_and_controls() {
    let dir = scratch("cli-client");
    let config = dir.join("gonio.toml");
    let db = format!("sqlite://{}", dir.join("gonio.db").display());
    std::fs::write(
        &config,
        format!(
            "listen = \"127.0.0.1:0\"\ndatabase = \"{db}\"\n{}",
            gonio_instrument("gonio-1", "")
        ),
    )
    .unwrap();
    let cfg = config.to_str().unwrap();
    let bad_scope = gonio(
        &[
            "token", "create", "--config", cfg, "--name", "x", "--scope", "root",
        ],
        &[],
    );
    assert_ne!(bad_scope.status.code(), Some(0), "{}", text(&bad_scope));
    // No service listens yet: a network error has its own exit status, 4.
    let closed = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap()
    };
    let unreachable = gonio(
        &["scan", "list", "--server", &format!("http://{closed}")],
        &[("GONIO_TOKEN", "gsk_none")],
    );
    assert_eq!(unreachable.status.code(), Some(4), "{}", text(&unreachable));
    let t = gonio(
        &[
            "token", "create", "--config", cfg, "--name", "cli", "--scope", "operate",
        ],
        &[],
    );
    assert!(t.status.success(), "{}", text(&t));
    let token = String::from_utf8(t.stdout).unwrap().trim().to_string();
    assert!(token.starts_with("gsk_"), "{token}");
    let make = |name: &str, scope: &str, extra: &[&str]| {
        let mut args = vec![
            "token", "create", "--config", cfg, "--name", name, "--scope", scope,
        ];
        args.extend_from_slice(extra);
        let o = gonio(&args, &[]);
        assert!(o.status.success(), "{}", text(&o));
        String::from_utf8(o.stdout).unwrap().trim().to_string()
    };
    let admin = make("cli admin", "admin", &["--expires-in", "30d"]);
    let _spare = make("spare", "read", &[]);
    let bad_life = gonio(
        &[
            "token",
            "create",
            "--config",
            cfg,
            "--name",
            "y",
            "--scope",
            "read",
            "--expires-in",
            "3w",
        ],
        &[],
    );
    assert_eq!(bad_life.status.code(), Some(2), "{}", text(&bad_life));

    let mut child = Command::new(env!("CARGO_BIN_EXE_gonio"))
        .args(["serve", "--config", cfg])
        .env("GONIO_LOG", "warn")
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let _server = Server(child);
    let mut line = String::new();
    BufReader::new(stdout).read_line(&mut line).unwrap();
    let base = line
        .trim()
        .strip_prefix("gonio: listening on ")
        .unwrap()
        .to_string();
    let env = [
        ("GONIO_SERVER", base.as_str()),
        ("GONIO_TOKEN", token.as_str()),
    ];

    // Tokens listed and revoked by an admin, from the command line.
    let admin_env = [
        ("GONIO_SERVER", base.as_str()),
        ("GONIO_TOKEN", admin.as_str()),
    ];
    let listed = gonio(&["token", "list", "--json"], &admin_env);
    assert!(listed.status.success(), "{}", text(&listed));
    let tokens: serde_json::Value = serde_json::from_slice(&listed.stdout).unwrap();
    let spare_id = tokens
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["name"] == "spare")
        .unwrap()["id"]
        .to_string();
    let revoke = gonio(&["token", "revoke", &spare_id], &admin_env);
    assert!(revoke.status.success(), "{}", text(&revoke));
    let table = text(&gonio(&["token", "list"], &admin_env));
    let row = |name: &str| {
        table
            .lines()
            .find(|l| l.contains(name))
            .unwrap_or_else(|| panic!("{name} in {table}"))
            .to_string()
    };
    assert!(row("spare").ends_with("revoked"), "{table}");
    assert!(row("cli admin").ends_with("active"), "{table}");
    assert!(!table.contains(&admin), "no secret in the list");
    // An operator may not list tokens: the service refuses (403), exit 4.
    let refused = gonio(&["token", "list"], &env);
    assert_eq!(refused.status.code(), Some(4), "{}", text(&refused));
    assert!(text(&refused).contains("403"), "{}", text(&refused));

    let plan = dir.join("plan.json");
    std::fs::write(&plan, small_plan().to_string()).unwrap();

    // Samples and plans from the command line: create, list, the dry run.
    let sample = gonio(
        &[
            "samples",
            "create",
            "--name",
            "RS-5 grey",
            "--manufacturer",
            "Example Fabrics",
            "--product",
            "RS-5",
            "--thickness-mm",
            "0.6",
            "--openness",
            "0.05",
            "--device-type",
            "Woven shade",
            "--json",
        ],
        &env,
    );
    assert!(sample.status.success(), "{}", text(&sample));
    let created: serde_json::Value = serde_json::from_slice(&sample.stdout).unwrap();
    assert_eq!(created["product"], "RS-5");
    let samples = text(&gonio(&["samples", "list"], &env));
    assert!(
        samples
            .lines()
            .any(|l| l.contains("RS-5 grey") && l.contains("Woven shade")),
        "{samples}"
    );
    // Scenes: stored from the TOML `gonio scene` reads, listed, shown.
    let scene_file = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../docs/scenes/south-office.toml");
    let scene = gonio(
        &["scenes", "create", scene_file.to_str().unwrap(), "--json"],
        &env,
    );
    assert!(scene.status.success(), "{}", text(&scene));
    let stored_scene: serde_json::Value = serde_json::from_slice(&scene.stdout).unwrap();
    assert_eq!(stored_scene["components"], serde_json::json!(["tb", "rb"]));
    let scenes = text(&gonio(&["scenes", "list"], &env));
    assert!(
        scenes
            .lines()
            .any(|l| l.contains("Berkeley office, south facade") && l.contains("tb,rb")),
        "{scenes}"
    );
    let shown = text(&gonio(
        &["scenes", "show", &stored_scene["id"].to_string()],
        &env,
    ));
    assert!(shown.contains("[facade]"), "{shown}");
    let bad_scene = dir.join("bad-scene.toml");
    std::fs::write(&bad_scene, "name = \"x\"\nmargin_deg = \"wide\"\n").unwrap();
    let refused = gonio(&["scenes", "create", bad_scene.to_str().unwrap()], &env);
    assert_eq!(refused.status.code(), Some(1), "{}", text(&refused));
    assert!(text(&refused).contains("line 2"), "{}", text(&refused));
    let dry = gonio(
        &[
            "plans",
            "dry-run",
            "--plan",
            plan.to_str().unwrap(),
            "--instrument",
            "gonio-1",
        ],
        &env,
    );
    assert!(dry.status.success(), "{}", text(&dry));
    assert!(
        text(&dry).starts_with("bsdf: ")
            && text(&dry).contains(" points ")
            && text(&dry).contains("about 0:"),
        "{}",
        text(&dry)
    );
    let stored = gonio(
        &[
            "plans",
            "create",
            "--name",
            "small",
            "--plan",
            plan.to_str().unwrap(),
        ],
        &env,
    );
    assert!(
        text(&stored).contains("plan 1 created"),
        "{}",
        text(&stored)
    );
    let plans = text(&gonio(&["plans", "list", "--json"], &env));
    assert!(plans.contains("\"small\""), "{plans}");
    let bad_plan = dir.join("bad-plan.json");
    std::fs::write(
        &bad_plan,
        r#"{"bsdf": {"incident": [], "coverage": "sphere", "step_deg": 30}}"#,
    )
    .unwrap();
    let refused = gonio(
        &["plans", "dry-run", "--plan", bad_plan.to_str().unwrap()],
        &env,
    );
    assert_eq!(refused.status.code(), Some(1), "{}", text(&refused));
    assert!(
        text(&refused).contains("/plan/bsdf/incident"),
        "{}",
        text(&refused)
    );
    let submit = gonio(
        &[
            "scan",
            "submit",
            "--instrument",
            "gonio-1",
            "--plan",
            plan.to_str().unwrap(),
            "--watch",
        ],
        &env,
    );
    let out = text(&submit);
    assert_eq!(submit.status.code(), Some(0), "{out}");
    assert!(
        out.contains("scan 1 queued") && out.contains("scan 1: completed"),
        "{out}"
    );

    let list = gonio(&["scan", "list"], &env);
    assert!(text(&list).contains("completed"), "{}", text(&list));
    // The same as JSON, and one scan with the calibration it was normalised with.
    let listed = gonio(&["scan", "list", "--json"], &env);
    let page: serde_json::Value = serde_json::from_slice(&listed.stdout).unwrap();
    assert_eq!(page["scans"][0]["state"], "completed", "{page}");
    let shown = text(&gonio(&["scan", "show", "1"], &env));
    assert!(
        shown.contains("bsdf completed on gonio-1")
            && shown.contains("the simulated lab's detector"),
        "{shown}"
    );
    let one = gonio(&["scan", "show", "1", "--json"], &env);
    let one: serde_json::Value = serde_json::from_slice(&one.stdout).unwrap();
    assert_eq!(one["calibration"]["source"], "simulated_lab", "{one}");
    // A model of it: fitted (waiting with a spinner), listed, shown, its .gmod downloaded.
    let fitted = gonio(
        &[
            "models",
            "create",
            "--scan-id",
            "1",
            "--symmetry",
            "isotropic",
            "--wait",
            "--json",
        ],
        &env,
    );
    assert_eq!(fitted.status.code(), Some(0), "{}", text(&fitted));
    let view: serde_json::Value = serde_json::from_slice(&fitted.stdout).unwrap();
    assert_eq!(view["model"]["state"], "ready", "{view}");
    let model_id = view["model"]["id"].to_string();
    let models = text(&gonio(&["models", "list"], &env));
    assert!(
        models
            .lines()
            .any(|l| l.trim_start().starts_with(&model_id) && l.contains("ready")),
        "{models}"
    );
    let gmod = dir.join("scan-1.gmod");
    let got = gonio(
        &["models", "gmod", &model_id, "-o", gmod.to_str().unwrap()],
        &env,
    );
    assert!(got.status.success(), "{}", text(&got));
    assert!(std::fs::read(&gmod).unwrap().starts_with(b"GMOD"));
    let missing = gonio(&["models", "show", "999"], &env);
    assert_eq!(missing.status.code(), Some(1), "{}", text(&missing));
    assert!(text(&missing).contains("404"), "{}", text(&missing));
    // Controls on a finished scan are refused with the reason; exit 1.
    let pause = gonio(&["scan", "pause", "1"], &env);
    assert_eq!(pause.status.code(), Some(1), "{}", text(&pause));
    assert!(text(&pause).contains("409"), "{}", text(&pause));
    // A refused plan names its field.
    std::fs::write(&plan, r#"{"bsdf": {"incident": [{"theta_deg": 200, "phi_deg": 0}], "coverage": "sphere", "step_deg": 30}}"#).unwrap();
    let bad = gonio(
        &[
            "scan",
            "submit",
            "--instrument",
            "gonio-1",
            "--plan",
            plan.to_str().unwrap(),
        ],
        &env,
    );
    assert_eq!(bad.status.code(), Some(1));
    assert!(
        text(&bad).contains("/plan/bsdf/incident/0/theta_deg"),
        "{}",
        text(&bad)
    );
    // Submit, pause (a queued or running scan), resume, abort.
    std::fs::write(&plan, small_plan().to_string()).unwrap();
    let s = gonio(
        &[
            "scan",
            "submit",
            "--instrument",
            "gonio-1",
            "--plan",
            plan.to_str().unwrap(),
            "--idempotency-key",
            "k1",
        ],
        &env,
    );
    assert!(text(&s).contains("scan 2 queued"), "{}", text(&s));
    let again = gonio(
        &[
            "scan",
            "submit",
            "--instrument",
            "gonio-1",
            "--plan",
            plan.to_str().unwrap(),
            "--idempotency-key",
            "k1",
        ],
        &env,
    );
    assert!(
        text(&again).contains("scan 2 queued"),
        "the same key, the same scan: {}",
        text(&again)
    );
    for verb in ["pause", "resume", "abort"] {
        let o = gonio(&["scan", verb, "2"], &env);
        // The scan may finish between two commands; then the control is refused, never lost.
        assert!(
            o.status.code() == Some(0) || text(&o).contains("409"),
            "{verb}: {}",
            text(&o)
        );
    }
    let unauth = gonio(
        &["scan", "list"],
        &[("GONIO_SERVER", base.as_str()), ("GONIO_TOKEN", "nope")],
    );
    assert_ne!(unauth.status.code(), Some(0));
}
