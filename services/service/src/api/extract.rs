//! Path and query extractors whose refusals are problems naming the parameter, like every other
//! refusal of the API (axum's own answer plain text).

use super::ApiError;
use crate::plan::FieldError;
use axum::extract::FromRequestParts;
use axum::extract::path::ErrorKind;
use axum::extract::rejection::PathRejection;
use axum::http::request::Parts;

/// `axum::extract::Path`, refusing with 400 and the parameter's name.
#[derive(Debug)]
pub struct Path<T>(pub T);

impl<T, S> FromRequestParts<S> for Path<T>
where
    T: serde::de::DeserializeOwned + Send,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        match axum::extract::Path::<T>::from_request_parts(parts, state).await {
            Ok(axum::extract::Path(v)) => Ok(Path(v)),
            Err(PathRejection::FailedToDeserializePathParams(e)) => {
                let (name, detail) = match e.kind() {
                    ErrorKind::ParseErrorAtKey {
                        key,
                        value,
                        expected_type,
                    } => (
                        key.clone(),
                        format!("{value:?} is not {}", a(expected_type)),
                    ),
                    ErrorKind::ParseError {
                        value,
                        expected_type,
                    } => (
                        "id".into(),
                        format!("{value:?} is not {}", a(expected_type)),
                    ),
                    other => ("path".into(), other.to_string()),
                };
                Err(ApiError::BadParameter(FieldError::new(name, detail)))
            }
            Err(other) => Err(ApiError::BadParameter(FieldError::new(
                "path",
                other.body_text(),
            ))),
        }
    }
}

/// What a path parameter should have been, in words.
fn a(expected_type: &str) -> &'static str {
    match expected_type {
        "i64" | "i32" | "u32" | "u64" => "an integer",
        _ => "a valid value",
    }
}

/// `axum::extract::Query`, refusing with 400 and the parameter's name where serde gives it.
#[derive(Debug)]
pub struct Query<T>(pub T);

impl<T, S> FromRequestParts<S> for Query<T>
where
    T: serde::de::DeserializeOwned,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Self::Rejection> {
        let raw = parts.uri.query().unwrap_or("");
        let de = serde_urlencoded::Deserializer::new(form_urlencoded::parse(raw.as_bytes()));
        serde_path_to_error::deserialize(de).map(Query).map_err(
            |e: serde_path_to_error::Error<serde_urlencoded::de::Error>| {
                let name = e.path().to_string();
                let name = if name.is_empty() || name == "." {
                    "query".to_string()
                } else {
                    name
                };
                ApiError::BadParameter(FieldError::new(name, e.into_inner().to_string()))
            },
        )
    }
}
