//! RFC 9457 problem details: every refusal is `application/problem+json` with a `type` URI that
//! names the problem, and, for bad input, `errors[]` naming each refused field by JSON pointer.
//! Internal failures are logged where they are turned into a response, never shown.

use crate::plan::FieldError;
use axum::extract::{FromRequest, Request};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use gonio_store::StoreError;
use serde::Serialize;

const TYPE_BASE: &str = "https://gonio.invalid/problems/";

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Problem {
    #[serde(rename = "type")]
    pub type_uri: String,
    pub title: String,
    pub status: u16,
    pub detail: String,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub errors: Vec<FieldError>,
}

#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    #[error("the body is not valid JSON: {detail}")]
    MalformedJson { detail: String, pointer: String },
    #[error("the request is invalid")]
    Invalid(Vec<FieldError>),
    #[error("{what} {id} does not exist")]
    NotFound { what: &'static str, id: String },
    /// A body field that names a resource which does not exist.
    #[error("{}: {}", .0.pointer, .0.detail)]
    ReferenceNotFound(FieldError),
    /// A body the schema allows but this lab cannot carry out: rules across fields (a plan's
    /// total points), the instrument's limits and configuration, the referenced resources'
    /// states. Each reason names its field.
    #[error("the request cannot be carried out")]
    Unsatisfiable(Vec<FieldError>),
    #[error("{0}")]
    Conflict(String),
    #[error("no bearer token, or not a live one")]
    Unauthenticated,
    #[error("this token lacks scope `{0}`")]
    MissingScope(crate::auth::Scope),
    /// A signed-in browser's state change without its session's CSRF token.
    #[error("the request does not carry this session's CSRF token (X-CSRF-Token); reload the page")]
    CsrfRejected,
    #[error("Idempotency-Key {0:?} was used with a different request")]
    IdempotencyKeyReused(String),
    #[error("{}: {}", .0.pointer, .0.detail)]
    BadParameter(FieldError),
    #[error("expected Content-Type: application/json")]
    UnsupportedMediaType,
    /// A body over the operation's limit, in bytes.
    #[error("the body is larger than {0} bytes")]
    TooLarge(usize),
    /// A certification the file's QA gate does not allow; each failed check in words.
    #[error("the file may not be certified: {}", .0.join("; "))]
    CertificationRefused(Vec<String>),
    /// A job that ended in failure, with its reason.
    #[error("job {job} failed: {reason}")]
    JobFailed { job: i64, reason: String },
    #[error("{0}")]
    NotConfigured(String),
    /// The request was not read and answered within the service's bound.
    #[error("the request took longer than {0:?} (a body sent too slowly?)")]
    TimedOut(std::time::Duration),
    #[error(transparent)]
    Store(StoreError),
    #[error("{0}")]
    Internal(String),
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::NotFound { what, id } => ApiError::NotFound { what, id },
            StoreError::Conflict { .. } => ApiError::Conflict(e.to_string()),
            other => ApiError::Store(other),
        }
    }
}

impl ApiError {
    fn parts(&self) -> (StatusCode, &'static str, &'static str) {
        match self {
            ApiError::MalformedJson { .. } => {
                (StatusCode::BAD_REQUEST, "malformed-json", "Malformed JSON")
            }
            ApiError::Invalid(_) => (
                StatusCode::UNPROCESSABLE_ENTITY,
                "invalid-request",
                "Invalid request",
            ),
            ApiError::NotFound { .. } => (StatusCode::NOT_FOUND, "not-found", "Not found"),
            ApiError::ReferenceNotFound(_) => (
                StatusCode::NOT_FOUND,
                "reference-not-found",
                "Referenced resource not found",
            ),
            ApiError::Unsatisfiable(_) => (
                StatusCode::CONFLICT,
                "unsatisfiable",
                "Request cannot be carried out",
            ),
            ApiError::Conflict(_) => (StatusCode::CONFLICT, "conflict", "Conflict"),
            ApiError::Unauthenticated => (
                StatusCode::UNAUTHORIZED,
                "unauthenticated",
                "Unauthenticated",
            ),
            ApiError::MissingScope(_) => (
                StatusCode::FORBIDDEN,
                "insufficient-scope",
                "Insufficient scope",
            ),
            ApiError::CsrfRejected => (
                StatusCode::FORBIDDEN,
                "csrf-token-mismatch",
                "CSRF token missing or wrong",
            ),
            // The key's first request is stored state this one contradicts.
            ApiError::IdempotencyKeyReused(_) => (
                StatusCode::CONFLICT,
                "idempotency-key-reused",
                "Idempotency-Key reused",
            ),
            ApiError::BadParameter(_) => {
                (StatusCode::BAD_REQUEST, "bad-parameter", "Bad parameter")
            }
            ApiError::TooLarge(_) => (
                StatusCode::PAYLOAD_TOO_LARGE,
                "payload-too-large",
                "Payload too large",
            ),
            ApiError::UnsupportedMediaType => (
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "unsupported-media-type",
                "Unsupported media type",
            ),
            // Both answer for the state of a resource, not for the request's shape.
            ApiError::CertificationRefused(_) => (
                StatusCode::CONFLICT,
                "certification-refused",
                "Certification refused",
            ),
            ApiError::JobFailed { .. } => (StatusCode::CONFLICT, "job-failed", "Job failed"),
            ApiError::NotConfigured(_) => (
                StatusCode::SERVICE_UNAVAILABLE,
                "not-configured",
                "Not configured",
            ),
            ApiError::TimedOut(_) => (
                StatusCode::REQUEST_TIMEOUT,
                "request-timeout",
                "Request timeout",
            ),
            ApiError::Store(_) | ApiError::Internal(_) => (
                StatusCode::INTERNAL_SERVER_ERROR,
                "internal",
                "Internal error",
            ),
        }
    }

    pub fn problem(&self) -> Problem {
        let (status, slug, title) = self.parts();
        let errors = match self {
            ApiError::Invalid(e) | ApiError::Unsatisfiable(e) => e.clone(),
            ApiError::ReferenceNotFound(e) => vec![e.clone()],
            ApiError::MalformedJson { detail, pointer } => {
                vec![FieldError::new(pointer.clone(), detail.clone())]
            }
            ApiError::BadParameter(e) => vec![e.clone()],
            _ => vec![],
        };
        let detail = match self {
            ApiError::Store(_) | ApiError::Internal(_) => {
                "the service failed; the error is in its log".to_string()
            }
            ApiError::Invalid(e) | ApiError::Unsatisfiable(e) if e.len() == 1 => {
                format!("{}: {}", e[0].pointer, e[0].detail)
            }
            other => other.to_string(),
        };
        Problem {
            type_uri: format!("{TYPE_BASE}{slug}"),
            title: title.to_string(),
            status: status.as_u16(),
            detail,
            errors,
        }
    }

    pub fn invalid(pointer: impl Into<String>, detail: impl Into<String>) -> ApiError {
        ApiError::Invalid(vec![FieldError::new(pointer, detail)])
    }

    pub fn unsatisfiable(pointer: impl Into<String>, detail: impl Into<String>) -> ApiError {
        ApiError::Unsatisfiable(vec![FieldError::new(pointer, detail)])
    }

    pub fn missing(pointer: impl Into<String>, detail: impl Into<String>) -> ApiError {
        ApiError::ReferenceNotFound(FieldError::new(pointer, detail))
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let problem = self.problem();
        if matches!(self, ApiError::Store(_) | ApiError::Internal(_)) {
            tracing::error!(error = %self, "request failed");
        }
        let status =
            StatusCode::from_u16(problem.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
        let body = serde_json::to_vec(&problem).unwrap_or_default();
        let mut response = (status, body).into_response();
        response.headers_mut().insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/problem+json"),
        );
        match &self {
            ApiError::Unauthenticated => {
                response.headers_mut().insert(
                    header::WWW_AUTHENTICATE,
                    HeaderValue::from_static("Bearer error=\"invalid_token\""),
                );
            }
            ApiError::MissingScope(_) => {
                response.headers_mut().insert(
                    header::WWW_AUTHENTICATE,
                    HeaderValue::from_static("Bearer error=\"insufficient_scope\""),
                );
            }
            _ => {}
        }
        response
    }
}

/// A JSON body whose every rejection is a problem naming the field: syntax errors are 400 with
/// the line and column, wrong types, missing and unknown fields are 422 with the JSON pointer.
#[derive(Debug)]
pub struct ApiJson<T> {
    pub value: T,
    /// The raw body, for the idempotency fingerprint.
    pub raw: axum::body::Bytes,
}

impl<T, S> FromRequest<S> for ApiJson<T>
where
    T: serde::de::DeserializeOwned,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        let json = req
            .headers()
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .is_some_and(|v| v.starts_with("application/json"));
        if !json {
            return Err(ApiError::UnsupportedMediaType);
        }
        let raw = axum::body::Bytes::from_request(req, state)
            .await
            .map_err(|e| {
                if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
                    ApiError::TooLarge(super::MAX_BODY_BYTES)
                } else {
                    ApiError::MalformedJson {
                        detail: e.to_string(),
                        pointer: String::new(),
                    }
                }
            })?;
        let value = parse_json(&raw)?;
        Ok(ApiJson { value, raw })
    }
}

/// Parses with the path of the failing field kept, as a JSON pointer. A number with no
/// fraction is an integer, as JSON Schema counts it (`2.0` is the integer 2).
pub fn parse_json<T: serde::de::DeserializeOwned>(raw: &[u8]) -> Result<T, ApiError> {
    let mut value: serde_json::Value =
        serde_json::from_slice(raw).map_err(|e| ApiError::MalformedJson {
            detail: e.to_string(),
            pointer: String::new(),
        })?;
    integral_as_integer(&mut value);
    serde_path_to_error::deserialize(value).map_err(|e| {
        let pointer = pointer_of(e.path());
        ApiError::Invalid(vec![FieldError::new(pointer, e.into_inner().to_string())])
    })
}

/// Rewrites every float with no fraction that an i64 or u64 holds as that integer.
fn integral_as_integer(v: &mut serde_json::Value) {
    use serde_json::Value;
    match v {
        Value::Number(n) => {
            if let Some(f) = n.as_f64().filter(|_| n.is_f64())
                && f.fract() == 0.0
            {
                if (-9.223_372_036_854_776e18..9.223_372_036_854_776e18).contains(&f) {
                    *v = Value::from(f as i64);
                } else if (0.0..1.844_674_407_370_955_2e19).contains(&f) {
                    *v = Value::from(f as u64);
                }
            }
        }
        Value::Array(items) => items.iter_mut().for_each(integral_as_integer),
        Value::Object(map) => map.values_mut().for_each(integral_as_integer),
        _ => {}
    }
}

fn pointer_of(path: &serde_path_to_error::Path) -> String {
    use serde_path_to_error::Segment;
    let mut s = String::new();
    for seg in path.iter() {
        match seg {
            Segment::Seq { index } => s.push_str(&format!("/{index}")),
            Segment::Map { key } => {
                s.push_str(&format!("/{}", key.replace('~', "~0").replace('/', "~1")))
            }
            Segment::Enum { variant } => s.push_str(&format!("/{variant}")),
            Segment::Unknown => s.push_str("/?"),
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::ScanRequest;

    #[test]
    fn an_unknown_field_is_named_by_its_pointer() {
        let e = parse_json::<ScanRequest>(br#"{"instrument":"g","plan":{"bsdf":{"incident":[],"coverage":"sphere","step_deg":5,"colour":1}}}"#).unwrap_err();
        let p = e.problem();
        assert_eq!(p.status, 422);
        assert_eq!(p.errors[0].pointer, "/plan/bsdf/colour", "{p:?}");
        assert!(p.errors[0].detail.contains("unknown field"), "{p:?}");
    }

    #[test]
    fn a_wrong_type_and_a_syntax_error() {
        let e = parse_json::<ScanRequest>(br#"{"instrument":"g","plan":{"bsdf":{"incident":[{"theta_deg":"ten","phi_deg":0}],"coverage":"sphere","step_deg":5}}}"#).unwrap_err();
        assert_eq!(
            e.problem().errors[0].pointer,
            "/plan/bsdf/incident/0/theta_deg"
        );
        let e = parse_json::<ScanRequest>(br#"{"instrument": "#).unwrap_err();
        assert_eq!(e.problem().status, 400);
    }
}
