//! The embedded page, `/api/info`, errors as JSON and the request guards.

use std::sync::Arc;

use axum::Json;
use axum::extract::{Request, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use nereis::friction::Preset;
use serde::de::DeserializeOwned;

use super::AppState;

const INDEX_HTML: &str = include_str!("../console_assets/index.html");
const APP_JS: &str = include_str!("../console_assets/app.js");
const STYLE_CSS: &str = include_str!("../console_assets/style.css");

/// Largest request body accepted (bytes).
pub const MAX_BODY: usize = 64 * 1024;

/// An error answer: a status and `{"error": message}`.
#[derive(Debug)]
pub struct ApiError {
    /// The HTTP status (4xx for the client's mistakes).
    pub status: StatusCode,
    /// What went wrong, naming the field.
    pub message: String,
}

impl ApiError {
    /// 400 Bad Request.
    pub fn bad(message: impl Into<String>) -> Self {
        Self {
            status: StatusCode::BAD_REQUEST,
            message: message.into(),
        }
    }
    /// Any status.
    pub fn new(status: StatusCode, message: impl Into<String>) -> Self {
        Self {
            status,
            message: message.into(),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (
            self.status,
            Json(serde_json::json!({ "error": self.message })),
        )
            .into_response()
    }
}

/// Parses a JSON request body: `application/json` only (so that a page of another origin cannot
/// send it without a CORS preflight, which this server never grants), at most [`MAX_BODY`]
/// bytes, unknown keys rejected by the target type.
pub fn parse_json<T: DeserializeOwned>(headers: &HeaderMap, body: &[u8]) -> Result<T, ApiError> {
    let json = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split(';').next())
        .is_some_and(|v| v.trim().eq_ignore_ascii_case("application/json"));
    if !json {
        return Err(ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "expected Content-Type: application/json",
        ));
    }
    if body.len() > MAX_BODY {
        return Err(ApiError::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            format!("request body over {MAX_BODY} bytes"),
        ));
    }
    serde_json::from_slice(body).map_err(|e| ApiError::bad(format!("invalid request: {e}")))
}

/// Refuses requests whose `Host` is not the address the server was reached on by loopback
/// (against DNS rebinding), unless the server listens on another address by choice.
pub async fn check_host(request: Request, next: Next) -> Response {
    let host = request
        .headers()
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .unwrap_or_default()
        .to_owned();
    let name = match host.rsplit_once(':') {
        Some((h, p)) if p.chars().all(|c| c.is_ascii_digit()) => h,
        _ => host.as_str(),
    };
    let loopback = matches!(name, "127.0.0.1" | "localhost" | "[::1]")
        || name
            .parse::<std::net::Ipv4Addr>()
            .is_ok_and(|ip| ip.is_loopback());
    if !loopback && !host.is_empty() && !REMOTE.load(std::sync::atomic::Ordering::Relaxed) {
        return ApiError::new(
            StatusCode::FORBIDDEN,
            format!("Host {host:?} is not a loopback address"),
        )
        .into_response();
    }
    next.run(request).await
}

/// Set by `--allow-remote` with a non-loopback `--listen`.
pub static REMOTE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

fn asset(content_type: &'static str, body: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, content_type),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        body,
    )
        .into_response()
}

/// `GET /`.
pub async fn index() -> Response {
    asset("text/html; charset=utf-8", INDEX_HTML)
}

/// `GET /app.js`.
pub async fn app_js() -> Response {
    asset("text/javascript; charset=utf-8", APP_JS)
}

/// `GET /style.css`.
pub async fn style_css() -> Response {
    asset("text/css; charset=utf-8", STYLE_CSS)
}

/// Anything else: 404 as JSON.
pub async fn not_found() -> Response {
    ApiError::new(StatusCode::NOT_FOUND, "no such page or endpoint").into_response()
}

/// `GET /api/info`: what the page needs to build its controls.
pub async fn info(State(state): State<Arc<AppState>>) -> Response {
    let presets: Vec<&str> = Preset::ALL.iter().map(|p| p.name()).collect();
    Json(serde_json::json!({
        "version": env!("CARGO_PKG_VERSION"),
        "scenario": state.initial,
        "presets": presets,
        "gait_kinds": ["forward", "turning", "rotation", "parking"],
        "laws": ["viscous", "coulomb", "general"],
        "models": ["dynamic", "quasi-static"],
        "protocols": super::streaming::PROTOCOLS,
        "serialport": cfg!(feature = "serialport"),
        "port": state.port,
        "limits": {
            "links": [2, super::sim::MAX_LINKS],
            "max_cycles": super::sim::MAX_CYCLES,
            "view_cycles": [1, super::sim::MAX_VIEW_CYCLES],
        },
    }))
    .into_response()
}
