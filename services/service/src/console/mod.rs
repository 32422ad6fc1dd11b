//! The web console: the lab's pages at `/`, rendered on the server (maud) from the same store
//! the API reads, with one stylesheet and one small script, and nothing fetched from elsewhere.
//!
//! Pages read; actions go through the API itself. The console's script calls `/v1` with the
//! session cookie and the CSRF header (see [`session`]), so every action is checked by the
//! handler that checks a script's bearer token, and a refusal is the same problem document,
//! whose detail the page shows. What a session's scopes do not allow is not offered.

mod lab;
mod layout;
mod records;
mod results;
pub mod session;
mod viewer;

use crate::api::App;
use axum::Router;
use axum::extract::{FromRef, FromRequestParts};
use axum::http::request::Parts;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Redirect, Response};
use axum::routing::{get, post};
pub use session::{Sessions, SignedIn};
use std::sync::Arc;

/// What the console keeps beside the API's state.
#[derive(Debug, Clone, Default)]
pub struct ConsoleState {
    pub sessions: Sessions,
    /// Cookies get `Secure` when the service serves TLS.
    pub secure_cookies: bool,
    /// Parsed files and models the viewer draws from, and files people uploaded to look at.
    pub viewer: Arc<viewer::ViewerCache>,
}

pub fn routes() -> Router<App> {
    Router::new()
        .route("/", get(lab::overview))
        .route("/sign-in", get(lab::sign_in_form).post(lab::sign_in))
        .route("/sign-out", post(lab::sign_out))
        .route("/scans", get(lab::scans))
        .route("/scans/{id}", get(lab::scan))
        .route("/samples", get(records::samples))
        .route("/plans", get(records::plans))
        .route("/models", get(results::models))
        .route("/models/{id}", get(results::model))
        .route("/files", get(results::files))
        .route("/files/{id}", get(results::file))
        .route("/viewer", get(viewer::page))
        .route("/certificates", get(results::certificates))
        .route("/console/console.css", get(stylesheet))
        .route("/console/console.js", get(script))
        .route("/console/scans/{id}/points", get(lab::scan_points))
        .route("/console/uploads", post(viewer::upload))
        .route("/console/verify", post(results::verify))
        .route(
            "/console/figures/hemisphere.png",
            get(viewer::hemisphere_png),
        )
        .route("/console/figures/totals.png", get(viewer::totals_png))
}

async fn stylesheet() -> Response {
    asset(
        include_str!("assets/console.css"),
        "text/css; charset=utf-8",
    )
}

async fn script() -> Response {
    asset(
        include_str!("assets/console.js"),
        "text/javascript; charset=utf-8",
    )
}

fn asset(body: &'static str, media: &'static str) -> Response {
    let mut r = body.into_response();
    let h = r.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(media));
    h.insert(
        header::CACHE_CONTROL,
        HeaderValue::from_static("private, max-age=300"),
    );
    r
}

/// A signed-in browser, for the console's own routes. Pages without a session go to the sign-in
/// page; the console's JSON routes answer 401.
#[derive(Debug)]
pub struct Console(pub SignedIn);

#[derive(Debug)]
pub enum NotSignedIn {
    Page(String),
    Data,
    Store(gonio_store::StoreError),
}

impl IntoResponse for NotSignedIn {
    fn into_response(self) -> Response {
        match self {
            NotSignedIn::Page(next) => {
                Redirect::to(&format!("/sign-in?next={}", layout::url_encode(&next)))
                    .into_response()
            }
            NotSignedIn::Data => crate::api::ApiError::Unauthenticated.into_response(),
            NotSignedIn::Store(e) => crate::api::ApiError::from(e).into_response(),
        }
    }
}

impl<S> FromRequestParts<S> for Console
where
    App: FromRef<S>,
    S: Send + Sync,
{
    type Rejection = NotSignedIn;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        let app = App::from_ref(state);
        let page = !parts.uri.path().starts_with("/console/");
        let refuse = || {
            if page {
                NotSignedIn::Page(
                    parts
                        .uri
                        .path_and_query()
                        .map(|p| p.as_str().to_string())
                        .unwrap_or_else(|| "/".into()),
                )
            } else {
                NotSignedIn::Data
            }
        };
        match app
            .console
            .sessions
            .of_request(&app.store, &parts.headers)
            .await
        {
            Ok(Some(s)) => Ok(Console(s)),
            Ok(None) => Err(refuse()),
            Err(e) => Err(NotSignedIn::Store(e)),
        }
    }
}

impl Console {
    /// A state-changing console route: the `X-CSRF-Token` header must be the session's.
    pub fn check_csrf(&self, headers: &axum::http::HeaderMap) -> Result<(), crate::api::ApiError> {
        if self.0.csrf_sent(headers) {
            Ok(())
        } else {
            Err(crate::api::ApiError::CsrfRejected)
        }
    }
}

/// An HTML page with its status.
pub fn html(status: StatusCode, markup: maud::Markup) -> Response {
    let mut r = (status, markup.into_string()).into_response();
    let h = r.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/html; charset=utf-8"),
    );
    // Pages show live state: never from a cache. Nothing may frame them, nothing loads from
    // elsewhere.
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(
            "default-src 'self'; img-src 'self' data:; style-src 'self'; script-src 'self'; \
             frame-ancestors 'none'; form-action 'self'",
        ),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    r
}
