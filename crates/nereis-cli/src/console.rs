//! `nereis console`: the gait console as a local web page.
//!
//! A small HTTP server (axum on tokio) serves an embedded page (`console_assets/`: plain HTML,
//! CSS and one JavaScript module, no build step, no network at run time) and a JSON API:
//!
//! * `GET /api/info`: presets, gait kinds, protocols, the initial scenario, whether serial
//!   ports are built in.
//! * `POST /api/simulate`: a scenario (the scenario file's keys, as JSON) to the steady state
//!   through `nereis::metrics`; the steady cycle's metrics, the last cycles' link poses for the
//!   animation and one cycle of joint angles.
//! * `GET /api/stream`, `POST /api/stream/start`, `POST /api/stream/stop`: one servo stream
//!   at a time, owned by the server (to a capture file, or a serial port with the `serialport`
//!   feature); stop is checked every frame and ends with the safe pose.
//!
//! Bad input gets a 4xx answer with `{"error": "..."}`; simulations run on blocking threads
//! with a time cap and are cancelled when the page drops the request.

#[path = "console/http.rs"]
mod http;
#[path = "console/sim.rs"]
mod sim;
#[path = "console/streaming.rs"]
mod streaming;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use axum::Router;
use axum::routing::{get, post};

use crate::{CliError, scenario};

/// The arguments of `nereis console`.
#[derive(Debug, clap::Args)]
pub struct ConsoleArgs {
    /// A scenario file (TOML) to start from (default: the forward gait on fine sand).
    scenario: Option<PathBuf>,
    /// A serial port to preselect for streaming (e.g. /dev/ttyACM0).
    #[arg(long, value_name = "PATH")]
    port: Option<String>,
    /// The address to listen on (port 0 picks a free port).
    #[arg(long, value_name = "ADDR:PORT", default_value = "127.0.0.1:8317")]
    listen: SocketAddr,
    /// Allow a non-loopback --listen address (anyone who can reach it can drive the robot).
    #[arg(long)]
    allow_remote: bool,
    /// Wall-clock cap on one simulation request, seconds.
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    sim_timeout: f64,
}

/// What the handlers share.
pub struct AppState {
    /// The scenario the page starts from (the file's keys, as JSON).
    pub initial: serde_json::Value,
    /// The preselected serial port.
    pub port: Option<String>,
    /// Wall-clock cap on one simulation.
    pub sim_timeout: std::time::Duration,
    /// Simulations running at once (at most two, for the two cores of a small machine).
    pub sim_slots: Arc<tokio::sync::Semaphore>,
    /// The one stream.
    pub stream: streaming::Streamer,
}

const DEFAULT_SCENARIO: &str = r#"
[substrate]
preset = "fine-sand-single-blade-transverse"
[gait]
kind = "forward"
amplitude_deg = 30.0
frequency_hz = 1.0
"#;

/// The router of the console (every endpoint).
pub fn router(state: Arc<AppState>) -> Router {
    Router::new()
        .route("/", get(http::index))
        .route("/app.js", get(http::app_js))
        .route("/style.css", get(http::style_css))
        .route("/api/info", get(http::info))
        .route("/api/simulate", post(sim::simulate))
        .route("/api/stream", get(streaming::status))
        .route("/api/stream/start", post(streaming::start))
        .route("/api/stream/stop", post(streaming::stop))
        .fallback(http::not_found)
        .layer(axum::middleware::from_fn(http::check_host))
        .with_state(state)
}

/// Runs `nereis console`.
pub fn run(a: &ConsoleArgs) -> Result<(), CliError> {
    if !a.listen.ip().is_loopback() && !a.allow_remote {
        return Err(CliError::user(format!(
            "--listen {}: not a loopback address; the console drives real servos, so add \
             --allow-remote to listen on it anyway",
            a.listen
        )));
    }
    if !(a.sim_timeout.is_finite() && a.sim_timeout > 0.0 && a.sim_timeout <= 3600.0) {
        return Err(CliError::user(format!(
            "--sim-timeout {}: expected seconds from 0 to 3600",
            a.sim_timeout
        )));
    }
    if !a.listen.ip().is_loopback() {
        http::REMOTE.store(true, std::sync::atomic::Ordering::Relaxed);
    }
    let (text, name) = match &a.scenario {
        Some(p) => (scenario::read_text(p)?, p.clone()),
        None => (
            DEFAULT_SCENARIO.to_owned(),
            PathBuf::from("default scenario"),
        ),
    };
    let file = scenario::ScenarioFile::parse(&name, &text)?;
    let checked = scenario::checked(&name, &file)?;
    let table: toml::Table =
        toml::from_str(&text).map_err(|e| scenario::toml_error(&name, &text, &e))?;
    let mut initial = serde_json::to_value(&table)
        .map_err(|e| CliError::user(format!("{}: {e}", name.display())))?;
    // The page has one phase-lag field, in radians: resolve "2pi/N", "pi/4", ... here.
    if let Some(gait) = initial.get_mut("gait").and_then(|g| g.as_object_mut()) {
        gait.remove("phase_lag");
        gait.insert(
            "phase_lag_rad".into(),
            checked.gait.phase_lag_for(checked.robot.links).into(),
        );
    }
    let state = Arc::new(AppState {
        initial,
        port: a.port.clone(),
        sim_timeout: std::time::Duration::from_secs_f64(a.sim_timeout),
        sim_slots: Arc::new(tokio::sync::Semaphore::new(2)),
        stream: streaming::Streamer::default(),
    });
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| CliError::run(format!("cannot start the server runtime: {e}")))?;
    runtime.block_on(serve(a.listen, state))
}

async fn serve(addr: SocketAddr, state: Arc<AppState>) -> Result<(), CliError> {
    let listener = tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|e| CliError::user(format!("--listen {addr}: cannot listen: {e}")))?;
    let local = listener
        .local_addr()
        .map_err(|e| CliError::run(format!("--listen {addr}: {e}")))?;
    if !local.ip().is_loopback() {
        eprintln!(
            "nereis: warning: listening on {local}, not on loopback: anyone who can reach this \
             address can run simulations and drive the servos"
        );
    }
    println!("nereis console: http://{local}/");
    use std::io::Write as _;
    let _ = std::io::stdout().flush();
    let shutdown_state = state.clone();
    axum::serve(listener, router(state))
        .with_graceful_shutdown(async move {
            let _ = tokio::signal::ctrl_c().await;
            eprintln!("nereis console: stopping");
            // Leave the servos at the safe pose before exiting.
            let s = shutdown_state;
            let _ = tokio::task::spawn_blocking(move || s.stream.stop_and_wait()).await;
        })
        .await
        .map_err(|e| CliError::run(format!("the server failed: {e}")))
}
