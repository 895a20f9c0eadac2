//! `nereis console`: the gait console as a local web page.
//!
//! A small HTTP server (axum on tokio, hyper's HTTP/1 connections with header and body read
//! time-outs) serves an embedded page (`console_assets/`: plain HTML, CSS and one JavaScript
//! module, no build step, no network at run time) and a JSON API:
//!
//! * `GET /api/info`: presets, gait kinds, protocols, the initial scenario, whether serial
//!   ports are built in.
//! * `POST /api/simulate`: a scenario (the scenario file's keys, as JSON) to the steady state
//!   through `nereis::metrics`; the steady cycle's metrics, the last cycles' link poses for the
//!   animation and one cycle of joint angles. A scenario with `control` (`[control]`: a
//!   waypoint follower or a heading controller) runs its closed loop as `nereis simulate` does
//!   and answers `reached`, `time_s`, `path_length_m`, `final_position_m` and the path of the
//!   centre of mass; at most 64 waypoints within 100 m, `max_time_s` up to 600 s
//!   (`console/request.rs`).
//! * `GET /api/stream`, `POST /api/stream/start`, `POST /api/stream/stop`: one servo stream
//!   at a time, owned by the server (to a capture file in `--capture-dir`, or a serial port
//!   with the `serialport` feature); every end of a stream sends the safe pose, and a stop
//!   works in every state (a stream still starting ends before its first frame). The frames are
//!   the ones `nereis stream` sends for the same scenario: the gait (any kind, tables too), a
//!   CPG, or with `control` the closed loop.
//!
//! Bad input gets a 4xx answer with `{"error": "..."}`; simulations run on blocking threads
//! with a time cap and are cancelled when the page drops the request; at most `--sim-slots`
//! run at once and the others wait, one queue per client address, clients served in turn
//! (`console/queue.rs`).
//!
//! Remote use (`--allow-remote`) needs the access token on every request (`--token`, or a
//! random one printed at start): `Authorization: Bearer TOKEN`, the `nereis_token` cookie
//! that opening `/?token=TOKEN` sets, or `?token=TOKEN`. The `Host` header (exactly one; an
//! absolute-form target must name the same host) must always name a loopback address, the
//! listen address or a name given with `--allow-host`.

#[path = "console/http.rs"]
mod http;
#[path = "console/queue.rs"]
mod queue;
#[path = "console/request.rs"]
mod request;
#[path = "console/sim.rs"]
mod sim;
#[path = "console/start.rs"]
mod start;
#[path = "console/streaming.rs"]
mod streaming;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use axum::Router;
use axum::routing::{get, post};

use nereis::metrics::GaitName;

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
    /// Allow a non-loopback --listen address; every request then needs the access token.
    #[arg(long)]
    allow_remote: bool,
    /// The access token for --allow-remote (default: a random one, printed at start); at
    /// least 16 characters.
    #[arg(long, value_name = "TOKEN", requires = "allow_remote")]
    token: Option<String>,
    /// A host name the page may be reached by besides the loopback names and the --listen
    /// address (the Host header check against DNS rebinding); repeatable.
    #[arg(long = "allow-host", value_name = "NAME")]
    allow_host: Vec<String>,
    /// The directory capture files are written into (created when needed).
    #[arg(long, value_name = "DIR", default_value = "out/console")]
    capture_dir: PathBuf,
    /// Wall-clock cap on one simulation request, seconds.
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    sim_timeout: f64,
    /// Simulations run at once (each checks its time cap before every step); more wait in one
    /// queue per client, clients served in turn.
    #[arg(long, default_value_t = 8, value_name = "N")]
    sim_slots: usize,
    /// Seconds a connection may take to send a request's headers, and its body.
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    read_timeout: f64,
}

/// What the handlers share.
pub struct AppState {
    /// The scenario the page starts from (the file's keys, as JSON).
    pub initial: serde_json::Value,
    /// The preselected serial port.
    pub port: Option<String>,
    /// Wall-clock cap on one simulation.
    pub sim_timeout: std::time::Duration,
    /// Simulations running at once (the operating system shares the cores between them, so a
    /// light request is not queued behind two heavy ones); more wait, clients served in turn.
    pub sim_queue: Arc<queue::SimQueue>,
    /// The one stream.
    pub stream: streaming::StreamOwner,
    /// The request guards: allowed hosts, the token, the body time-out.
    pub access: http::Access,
}

/// Most simulation requests waiting for a slot; more are refused (503).
const MAX_WAITING_SIMS: usize = 64;

/// Most connections open at once; more are closed at once.
const MAX_CONNECTIONS: usize = 256;
/// Longest life of one connection (keep-alive included); the page reconnects.
const MAX_CONNECTION_AGE: std::time::Duration = std::time::Duration::from_secs(120);

const DEFAULT_SCENARIO: &str = r#"
[substrate]
preset = "fine-sand-single-blade-transverse"
[gait]
kind = "forward"
amplitude_deg = 30.0
frequency_hz = 1.0
"#;

/// The gait kinds the page offers, the library's one spelling each (`GaitName::name`).
pub const GAIT_KINDS: [GaitName; 7] = [
    GaitName::Forward,
    GaitName::Turning,
    GaitName::Rotation,
    GaitName::Parking,
    GaitName::Serpenoid,
    GaitName::Table,
    GaitName::Cpg,
];

/// Whether `[gait]` of this kind takes `phase_lag_rad` (the paper's kinds and the CPG).
fn takes_phase_lag(kind: GaitName) -> bool {
    kind.paper_kind().is_some() || kind == GaitName::Cpg
}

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
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            http::guard,
        ))
        .with_state(state)
}

/// Runs `nereis console`.
pub fn run(a: &ConsoleArgs) -> Result<(), CliError> {
    if !a.listen.ip().is_loopback() && !a.allow_remote {
        return Err(CliError::user(format!(
            "--listen {}: not a loopback address; the console drives real servos, so add \
             --allow-remote to listen on it anyway (every request then needs the access token)",
            a.listen
        )));
    }
    if !(a.sim_timeout.is_finite() && a.sim_timeout > 0.0 && a.sim_timeout <= 3600.0) {
        return Err(CliError::user(format!(
            "--sim-timeout {}: expected seconds from 0 to 3600",
            a.sim_timeout
        )));
    }
    if !(a.read_timeout.is_finite() && a.read_timeout >= 0.1 && a.read_timeout <= 600.0) {
        return Err(CliError::user(format!(
            "--read-timeout {}: expected seconds from 0.1 to 600",
            a.read_timeout
        )));
    }
    if !(1..=64).contains(&a.sim_slots) {
        return Err(CliError::user(format!(
            "--sim-slots {}: expected a whole number from 1 to 64",
            a.sim_slots
        )));
    }
    let token = match (&a.token, a.allow_remote) {
        (Some(t), _) if t.len() < 16 || !t.chars().all(|c| c.is_ascii_graphic()) => {
            return Err(CliError::user(
                "--token: expected at least 16 printable ASCII characters without spaces",
            ));
        }
        (Some(t), _) => Some(t.clone()),
        (None, true) => Some(http::random_token()),
        (None, false) => None,
    };
    let mut hosts: Vec<String> = ["127.0.0.1", "localhost", "[::1]"]
        .iter()
        .map(|h| (*h).to_owned())
        .collect();
    let mut allow = |h: String| {
        if !hosts.contains(&h) {
            hosts.push(h);
        }
    };
    if !a.listen.ip().is_unspecified() {
        allow(match a.listen.ip() {
            std::net::IpAddr::V6(ip) => format!("[{ip}]"),
            ip => ip.to_string(),
        });
    }
    for h in &a.allow_host {
        let h = h.trim().to_ascii_lowercase();
        if h.is_empty() || h.contains(['/', ' ', ':']) && !h.starts_with('[') {
            return Err(CliError::user(format!(
                "--allow-host {h:?}: expected a host name or address without a port"
            )));
        }
        allow(h);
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
    let table: toml::Table = scenario::parse(&name, &text)?;
    let mut initial = serde_json::to_value(&table)
        .map_err(|e| CliError::user(format!("{}: {e}", name.display())))?;
    // The page has one phase-lag field, in radians: resolve "2pi/N", "pi/4", ... here, for the
    // kinds that take a phase lag (a serpenoid's comes from its wavelengths, a table's from
    // its phases: they get none, or the scenario would be refused when the page sends it back).
    if let Some(gait) = initial.get_mut("gait").and_then(|g| g.as_object_mut())
        && takes_phase_lag(checked.gait.kind)
    {
        gait.remove("phase_lag");
        gait.insert(
            "phase_lag_rad".into(),
            checked
                .gait
                .phase_lag_for(checked.robot.link_count())
                .into(),
        );
    }
    let read_timeout = std::time::Duration::from_secs_f64(a.read_timeout);
    let state = Arc::new(AppState {
        initial,
        port: a.port.clone(),
        sim_timeout: std::time::Duration::from_secs_f64(a.sim_timeout),
        sim_queue: queue::SimQueue::new(a.sim_slots, MAX_WAITING_SIMS),
        stream: streaming::StreamOwner::new(a.capture_dir.clone()),
        access: http::Access {
            hosts,
            token,
            body_timeout: read_timeout,
        },
    });
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| CliError::run(format!("cannot start the server runtime: {e}")))?;
    runtime.block_on(serve(a.listen, state, read_timeout))
}

async fn serve(
    addr: SocketAddr,
    state: Arc<AppState>,
    read_timeout: std::time::Duration,
) -> Result<(), CliError> {
    use hyper_util::rt::{TokioIo, TokioTimer};
    let listener = tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|e| CliError::user(format!("--listen {addr}: cannot listen: {e}")))?;
    let local = listener
        .local_addr()
        .map_err(|e| CliError::run(format!("--listen {addr}: {e}")))?;
    if !local.ip().is_loopback() {
        eprintln!(
            "nereis: warning: listening on {local}, not on loopback: anyone who can reach this \
             address and has the token can run simulations and drive the servos"
        );
    }
    eprintln!(
        "nereis console: allowed host names: {}; captures go to {}",
        state.access.hosts.join(", "),
        state.stream.capture_dir().display()
    );
    match &state.access.token {
        Some(t) => outln!("nereis console: http://{local}/?token={t}")?,
        None => outln!("nereis console: http://{local}/")?,
    }
    crate::files::flush_stdout()?;
    // Register SIGINT and SIGTERM before accepting anything.
    let signals = crate::stream::Signals::new();
    let mut shutdown = std::pin::pin!(signals.recv());
    let app = router(state.clone());
    let slots = Arc::new(tokio::sync::Semaphore::new(MAX_CONNECTIONS));
    loop {
        let accepted = tokio::select! {
            a = listener.accept() => a,
            () = &mut shutdown => break,
        };
        let Ok((tcp, peer)) = accepted else {
            // Out of file descriptors and the like: wait a little rather than spin.
            tokio::time::sleep(std::time::Duration::from_millis(50)).await;
            continue;
        };
        let Ok(permit) = slots.clone().try_acquire_owned() else {
            drop(tcp);
            continue;
        };
        // The peer's address keys the simulation queue's turns.
        let app = app
            .clone()
            .layer(axum::Extension(queue::ClientAddr(peer.ip())));
        let service = hyper_util::service::TowerToHyperService::new(app);
        tokio::spawn(async move {
            let _permit = permit;
            let mut builder = hyper::server::conn::http1::Builder::new();
            builder
                .timer(TokioTimer::new())
                .header_read_timeout(read_timeout);
            let conn = builder.serve_connection(TokioIo::new(tcp), service);
            let _ = tokio::time::timeout(MAX_CONNECTION_AGE, conn).await;
        });
    }
    eprintln!("nereis console: stopping");
    // Leave the servos at the safe pose before exiting.
    let s = state.clone();
    let last = tokio::task::spawn_blocking(move || s.stream.stop_and_wait())
        .await
        .unwrap_or_default();
    if last.get("id").is_some() {
        eprintln!(
            "nereis console: stream {}: {}, safe pose {}",
            last["id"],
            last["state"].as_str().unwrap_or("?"),
            if last["safe_pose_sent"] == true {
                "sent"
            } else {
                "NOT sent"
            }
        );
    }
    Ok(())
}
