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

/// The request guards of the console.
#[derive(Debug, Clone)]
pub struct Access {
    /// Host names (lower case, without port) the `Host` header may carry.
    pub hosts: Vec<String>,
    /// The access token every request must carry (`--allow-remote`), if any.
    pub token: Option<String>,
    /// Longest time to receive a request body.
    pub body_timeout: std::time::Duration,
}

/// The name of the cookie that carries the token.
pub const TOKEN_COOKIE: &str = "nereis_token";

/// A random token: 128 bits from the standard library's randomly keyed hasher (keys from the
/// operating system's random source), as 32 hex digits.
pub fn random_token() -> String {
    use std::hash::{BuildHasher, Hasher};
    let mut out = String::with_capacity(32);
    for k in 0..2u8 {
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        h.write_u8(k);
        h.write_u128(
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos()),
        );
        h.write_u32(std::process::id());
        out.push_str(&format!("{:016x}", h.finish()));
    }
    out
}

/// Equal strings, in time independent of where they differ.
fn same(a: &str, b: &str) -> bool {
    a.len() == b.len()
        && a.bytes()
            .zip(b.bytes())
            .fold(0u8, |acc, (x, y)| acc | (x ^ y))
            == 0
}

/// The token a request carries: `Authorization: Bearer`, the cookie, or `?token=`, and
/// whether it came in the query.
fn presented(request: &Request) -> (Option<String>, bool) {
    let headers = request.headers();
    if let Some(t) = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
    {
        return (Some(t.trim().to_owned()), false);
    }
    for cookies in headers.get_all(header::COOKIE) {
        if let Some(t) = cookies.to_str().ok().and_then(|c| {
            c.split(';')
                .filter_map(|kv| kv.trim().split_once('='))
                .find(|(k, _)| *k == TOKEN_COOKIE)
                .map(|(_, v)| v.to_owned())
        }) {
            return (Some(t), false);
        }
    }
    let query = request.uri().query().unwrap_or_default();
    let t = query
        .split('&')
        .filter_map(|kv| kv.split_once('='))
        .find(|(k, _)| *k == "token")
        .map(|(_, v)| v.to_owned());
    let in_query = t.is_some();
    (t, in_query)
}

/// The host a request names, lower case (empty when it names none, as HTTP/1.0 may): its one
/// `Host` header, which an absolute-form target (`GET http://HOST/...`) must repeat exactly.
/// Two `Host` headers, or an absolute-form target naming another host than the header (which
/// a proxy or the server could each read differently), are refused with a 400.
fn request_host(request: &Request) -> Result<String, ApiError> {
    let mut headers = request.headers().get_all(header::HOST).iter();
    let first = headers.next();
    if headers.next().is_some() {
        return Err(ApiError::bad(
            "more than one Host header: send exactly one, naming the console's address",
        ));
    }
    let host = match first {
        None => String::new(),
        Some(v) => v
            .to_str()
            .map_err(|_| ApiError::bad("the Host header is not plain ASCII text"))?
            .to_ascii_lowercase(),
    };
    let Some(authority) = request.uri().authority() else {
        return Ok(host);
    };
    let named = authority.as_str().to_ascii_lowercase();
    if !host.is_empty() && named != host {
        let shown = |t: &str| t.chars().take(64).collect::<String>();
        return Err(ApiError::bad(format!(
            "the request target names host {:?} but the Host header says {:?}: send the path \
             only (GET /api/...), or the same host in both",
            shown(&named),
            shown(&host)
        )));
    }
    Ok(named)
}

/// The request guards, in order: one `Host` header (an absolute-form target must name the
/// same host), and it must name an allowed host (against DNS rebinding); with a token, the
/// request must carry it (a token given in the query is kept as a cookie for the page's own
/// requests); the body must arrive within the time-out and be at most [`MAX_BODY`] bytes.
pub async fn guard(State(state): State<Arc<AppState>>, request: Request, next: Next) -> Response {
    let access = &state.access;
    let host = match request_host(&request) {
        Ok(h) => h,
        Err(e) => return e.into_response(),
    };
    let name = match host.rsplit_once(':') {
        Some((h, p)) if p.chars().all(|c| c.is_ascii_digit()) && !h.is_empty() => h,
        _ => host.as_str(),
    };
    let loopback_ip = name
        .parse::<std::net::Ipv4Addr>()
        .is_ok_and(|ip| ip.is_loopback());
    if !host.is_empty() && !loopback_ip && !access.hosts.iter().any(|h| h == name) {
        let shown: String = host.chars().take(64).collect();
        return ApiError::new(
            StatusCode::FORBIDDEN,
            format!(
                "Host {shown:?} is not allowed; allowed: {} (add names with --allow-host)",
                access.hosts.join(", ")
            ),
        )
        .into_response();
    }
    let mut set_cookie = None;
    if let Some(token) = &access.token {
        let (given, in_query) = presented(&request);
        if !given.as_deref().is_some_and(|g| same(g, token)) {
            return ApiError::new(
                StatusCode::UNAUTHORIZED,
                "this console needs its access token: open the address it printed at start \
                 (http://HOST:PORT/?token=...), or send Authorization: Bearer TOKEN",
            )
            .into_response();
        }
        if in_query {
            set_cookie = Some(format!(
                "{TOKEN_COOKIE}={token}; Path=/; HttpOnly; SameSite=Strict"
            ));
        }
    }
    let (parts, body) = request.into_parts();
    let bytes = match tokio::time::timeout(
        access.body_timeout,
        axum::body::to_bytes(body, MAX_BODY + 1),
    )
    .await
    {
        Err(_) => {
            return ApiError::new(
                StatusCode::REQUEST_TIMEOUT,
                format!(
                    "the request body did not arrive within {} s",
                    access.body_timeout.as_secs_f64()
                ),
            )
            .into_response();
        }
        Ok(Err(_)) => {
            return ApiError::new(
                StatusCode::PAYLOAD_TOO_LARGE,
                format!("request body over {MAX_BODY} bytes (or broken off)"),
            )
            .into_response();
        }
        Ok(Ok(b)) => b,
    };
    let request = Request::from_parts(parts, axum::body::Body::from(bytes));
    let mut response = next.run(request).await;
    if let Some(c) = set_cookie
        && let Ok(v) = c.parse()
    {
        response.headers_mut().insert(header::SET_COOKIE, v);
    }
    response
}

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
        "gait_kinds": super::GAIT_KINDS.map(|k| k.name()),
        "laws": ["viscous", "coulomb", "general"],
        "models": ["dynamic", "quasi-static"],
        "protocols": super::streaming::PROTOCOLS,
        "serialport": cfg!(feature = "serialport"),
        "port": state.port,
        "capture_dir": state.stream.capture_dir().display().to_string(),
        "limits": {
            "links": [2, super::sim::MAX_LINKS],
            "max_cycles": super::sim::MAX_CYCLES,
            "view_cycles": [1, super::sim::MAX_VIEW_CYCLES],
            "waypoints": super::request::MAX_WAYPOINTS,
            "waypoint_m": super::request::MAX_WAYPOINT_M,
            "control_time_s": super::request::MAX_CONTROL_TIME_S,
        },
    }))
    .into_response()
}
