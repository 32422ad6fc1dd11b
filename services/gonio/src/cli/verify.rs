//! `gonio verify FILE.xml CERT.json`: checks a file against its certificate, offline.

use super::output::{Output, say};
use super::{EXIT_CHECKS_FAILED, EXIT_OK};
use anyhow::Context;
use clap::Args;
use gonio_workers::certify::{CertificateFile, read_public_key, verify};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Args)]
pub struct VerifyArgs {
    file: PathBuf,
    certificate: PathBuf,
    /// The lab's public key (`gonio key generate`).
    #[arg(long, env = "GONIO_PUBLIC_KEY", default_value = "gonio-lab.pub")]
    public_key: PathBuf,
}

pub fn run(a: VerifyArgs, out: Output) -> anyhow::Result<ExitCode> {
    let file = std::fs::read(&a.file).with_context(|| format!("{}", a.file.display()))?;
    let text = std::fs::read_to_string(&a.certificate)
        .with_context(|| format!("{}", a.certificate.display()))?;
    let cert: CertificateFile = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a certificate", a.certificate.display()))?;
    let key = read_public_key(&a.public_key)?;
    let v = verify(&file, &cert, &key);
    let gate_passed = cert.certificate["qa"]["gate"]["passed"] == true;
    for p in &v.problems {
        say!(out, "FAIL: {p}");
    }
    if v.ok() {
        say!(
            out,
            "OK: {} is the certified file (SHA-256 {}), signed by key {}; QA gate {}",
            a.file.display(),
            v.file_sha256,
            cert.signature.key_id,
            if gate_passed { "passed" } else { "not passed" }
        );
    }
    out.document(&serde_json::json!({
        "file": a.file,
        "ok": v.ok(),
        "file_sha256": v.file_sha256,
        "key_id": cert.signature.key_id,
        "qa_gate_passed": gate_passed,
        "problems": v.problems,
    }))?;
    Ok(ExitCode::from(if v.ok() {
        EXIT_OK
    } else {
        EXIT_CHECKS_FAILED
    }))
}
