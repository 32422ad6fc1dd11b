//! Certificates: the lab's Ed25519 key pair, the canonical JSON of a certificate body, signing
//! and offline verification of a file against its certificate.
//!
//! A certificate file is `{"certificate": BODY, "signature": {...}}`; what is signed is the
//! canonical form of BODY (object keys sorted at every level, no whitespace, numbers as
//! serde_json writes them). BODY holds the file's SHA-256 and size, so the file and the
//! certificate are checked together: changing either breaks the check.

use ed25519_dalek::{Signature, Signer, SigningKey, Verifier, VerifyingKey};
use serde::{Deserialize, Serialize};
use std::io::Read;
use std::path::Path;

const SECRET_HEADER: &str = "gonio-ed25519-secret-key";
const PUBLIC_HEADER: &str = "gonio-ed25519-public-key";
/// The `format` of the certificate bodies this version writes.
pub const CERTIFICATE_FORMAT: &str = "gonio-certificate/1";

#[derive(Debug, thiserror::Error)]
pub enum CertError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not a gonio {what} key file")]
    BadKey { path: String, what: &'static str },
    #[error("not a certificate: {0}")]
    BadCertificate(String),
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex<const N: usize>(s: &str) -> Option<[u8; N]> {
    let s = s.trim();
    if s.len() != 2 * N || !s.is_ascii() {
        return None;
    }
    let mut out = [0u8; N];
    for (i, o) in out.iter_mut().enumerate() {
        *o = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).ok()?;
    }
    Some(out)
}

/// The short name of a public key: the first 16 hex digits of its SHA-256.
pub fn key_id(key: &VerifyingKey) -> String {
    gonio_store::sha256_hex(key.as_bytes())[..16].to_string()
}

/// The lab's signing key.
#[derive(Debug, Clone)]
pub struct LabKey {
    signing: SigningKey,
}

impl LabKey {
    /// A new key from operating-system randomness.
    pub fn generate() -> Result<LabKey, CertError> {
        let mut seed = [0u8; 32];
        std::fs::File::open("/dev/urandom")
            .and_then(|mut f| f.read_exact(&mut seed))
            .map_err(|source| CertError::Io {
                path: "/dev/urandom".into(),
                source,
            })?;
        Ok(LabKey {
            signing: SigningKey::from_bytes(&seed),
        })
    }

    pub fn read(path: &Path) -> Result<LabKey, CertError> {
        let text = read_text(path)?;
        let bad = || CertError::BadKey {
            path: path.display().to_string(),
            what: "secret",
        };
        let mut lines = text.lines();
        if lines.next().map(str::trim) != Some(SECRET_HEADER) {
            return Err(bad());
        }
        let seed = lines.next().and_then(unhex::<32>).ok_or_else(bad)?;
        Ok(LabKey {
            signing: SigningKey::from_bytes(&seed),
        })
    }

    /// Writes the secret key (mode 0600) and the public key beside it.
    pub fn write(&self, secret: &Path, public: &Path) -> Result<(), CertError> {
        let io = |p: &Path| {
            let p = p.display().to_string();
            move |source| CertError::Io { path: p, source }
        };
        {
            use std::io::Write;
            #[cfg(unix)]
            use std::os::unix::fs::OpenOptionsExt;
            let mut o = std::fs::OpenOptions::new();
            o.write(true).create_new(true);
            #[cfg(unix)]
            o.mode(0o600);
            let mut f = o.open(secret).map_err(io(secret))?;
            writeln!(f, "{SECRET_HEADER}\n{}", hex(self.signing.as_bytes())).map_err(io(secret))?;
        }
        std::fs::write(public, public_key_text(&self.verifying())).map_err(io(public))?;
        Ok(())
    }

    pub fn verifying(&self) -> VerifyingKey {
        self.signing.verifying_key()
    }

    /// Signs a certificate body: the certificate file's JSON.
    pub fn sign(&self, body: &serde_json::Value) -> CertificateFile {
        let sig = self.signing.sign(canonical_json(body).as_bytes());
        let key = self.verifying();
        CertificateFile {
            certificate: body.clone(),
            signature: SignatureBlock {
                algorithm: "Ed25519".into(),
                key_id: key_id(&key),
                public_key_hex: hex(key.as_bytes()),
                value_hex: hex(&sig.to_bytes()),
            },
        }
    }
}

fn read_text(path: &Path) -> Result<String, CertError> {
    std::fs::read_to_string(path).map_err(|source| CertError::Io {
        path: path.display().to_string(),
        source,
    })
}

pub fn public_key_hex(key: &VerifyingKey) -> String {
    hex(key.as_bytes())
}

pub fn public_key_text(key: &VerifyingKey) -> String {
    format!("{PUBLIC_HEADER}\n{}\n", hex(key.as_bytes()))
}

pub fn read_public_key(path: &Path) -> Result<VerifyingKey, CertError> {
    let text = read_text(path)?;
    let bad = || CertError::BadKey {
        path: path.display().to_string(),
        what: "public",
    };
    let mut lines = text.lines();
    if lines.next().map(str::trim) != Some(PUBLIC_HEADER) {
        return Err(bad());
    }
    let bytes = lines.next().and_then(unhex::<32>).ok_or_else(bad)?;
    VerifyingKey::from_bytes(&bytes).map_err(|_| bad())
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct SignatureBlock {
    pub algorithm: String,
    pub key_id: String,
    /// The signer's public key, for information: verification uses the lab's key, given
    /// separately.
    pub public_key_hex: String,
    pub value_hex: String,
}

/// A certificate as a file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct CertificateFile {
    #[cfg_attr(feature = "openapi", schema(value_type = Object))]
    pub certificate: serde_json::Value,
    pub signature: SignatureBlock,
}

/// Object keys sorted at every level, no whitespace.
pub fn canonical_json(v: &serde_json::Value) -> String {
    use serde_json::Value;
    match v {
        Value::Object(m) => {
            let mut keys: Vec<&String> = m.keys().collect();
            keys.sort();
            let parts: Vec<String> = keys
                .into_iter()
                .map(|k| format!("{}:{}", Value::String(k.clone()), canonical_json(&m[k])))
                .collect();
            format!("{{{}}}", parts.join(","))
        }
        Value::Array(a) => format!(
            "[{}]",
            a.iter().map(canonical_json).collect::<Vec<_>>().join(",")
        ),
        other => other.to_string(),
    }
}

/// The outcome of an offline check, every step named.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verification {
    pub file_sha256: String,
    pub certified_sha256: Option<String>,
    pub hash_matches: bool,
    pub size_matches: bool,
    pub key_matches: bool,
    pub signature_valid: bool,
    pub problems: Vec<String>,
}

impl Verification {
    pub fn ok(&self) -> bool {
        self.problems.is_empty()
    }
}

/// Checks a file against its certificate and the lab's public key.
pub fn verify(file: &[u8], cert: &CertificateFile, lab_key: &VerifyingKey) -> Verification {
    let mut problems = Vec::new();
    let file_sha256 = gonio_store::sha256_hex(file);
    let body = &cert.certificate;
    let certified_sha256 = body
        .pointer("/file/sha256")
        .and_then(|v| v.as_str())
        .map(str::to_string);
    let hash_matches = certified_sha256.as_deref() == Some(file_sha256.as_str());
    if !hash_matches {
        problems.push(format!(
            "the file's SHA-256 {file_sha256} is not the certified {}",
            certified_sha256.as_deref().unwrap_or("(none)")
        ));
    }
    let size_matches =
        body.pointer("/file/size_bytes").and_then(|v| v.as_u64()) == Some(file.len() as u64);
    if !size_matches {
        problems.push("the file's size is not the certified one".into());
    }
    if body.get("format").and_then(|v| v.as_str()) != Some(CERTIFICATE_FORMAT) {
        problems.push(format!(
            "the certificate's format is not {CERTIFICATE_FORMAT}"
        ));
    }
    let key_matches = cert.signature.key_id == key_id(lab_key);
    if !key_matches {
        problems.push(format!(
            "signed by key {}, not by the lab's key {}",
            cert.signature.key_id,
            key_id(lab_key)
        ));
    }
    let signature_valid = cert.signature.algorithm == "Ed25519"
        && unhex::<64>(&cert.signature.value_hex)
            .map(|b| Signature::from_bytes(&b))
            .is_some_and(|sig| {
                lab_key
                    .verify(canonical_json(body).as_bytes(), &sig)
                    .is_ok()
            });
    if !signature_valid {
        problems.push("the signature does not match the certificate under the lab's key".into());
    }
    Verification {
        file_sha256,
        certified_sha256,
        hash_matches,
        size_matches,
        key_matches,
        signature_valid,
        problems,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn body(file: &[u8]) -> serde_json::Value {
        json!({"format": CERTIFICATE_FORMAT, "file": {"sha256": gonio_store::sha256_hex(file),
               "size_bytes": file.len()}, "qa": {"passed": true, "ratio": 0.1}})
    }

    #[test]
    fn canonical_json_sorts_keys_at_every_level() {
        let v = json!({"b": 1, "a": {"d": [2, {"z": 0, "y": 0.5}], "c": "x"}});
        assert_eq!(
            canonical_json(&v),
            r#"{"a":{"c":"x","d":[2,{"y":0.5,"z":0}]},"b":1}"#
        );
    }

    #[test]
    fn a_signed_file_verifies_and_any_change_fails() {
        let key = LabKey::generate().unwrap();
        let file = b"<WindowElement/>".to_vec();
        let cert = key.sign(&body(&file));
        // Through the file form, as a user has it.
        let text = serde_json::to_string_pretty(&cert).unwrap();
        let cert: CertificateFile = serde_json::from_str(&text).unwrap();
        assert!(verify(&file, &cert, &key.verifying()).ok());
        let mut tampered = file.clone();
        tampered[1] = b'X';
        let v = verify(&tampered, &cert, &key.verifying());
        assert!(!v.hash_matches && !v.ok());
        let mut forged = cert.clone();
        forged.certificate["qa"]["passed"] = json!(false);
        let v = verify(&file, &forged, &key.verifying());
        assert!(v.hash_matches && !v.signature_valid && !v.ok());
        let other = LabKey::generate().unwrap();
        let v = verify(&file, &cert, &other.verifying());
        assert!(!v.key_matches && !v.signature_valid);
    }

    #[test]
    fn key_files_round_trip() {
        let dir = std::env::temp_dir().join(format!("gonio-key-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let key = LabKey::generate().unwrap();
        key.write(&dir.join("lab.key"), &dir.join("lab.pub"))
            .unwrap();
        let back = LabKey::read(&dir.join("lab.key")).unwrap();
        assert_eq!(back.verifying(), key.verifying());
        assert_eq!(
            read_public_key(&dir.join("lab.pub")).unwrap(),
            key.verifying()
        );
        assert!(LabKey::read(&dir.join("lab.pub")).is_err());
    }
}
