//! `POST /api/simulate`: a scenario to the steady state, then the cycles the page animates; or,
//! with `control`, its closed loop and the path of the centre of mass.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use axum::body::Bytes;
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode};
use axum::{Extension, Json};
use nereis::control::{ControlError, GaitCommand, Plant};
use nereis::dynamics::{Chain, ChainData, ChainError, Locomotor, RunStats};
use nereis::gaits::ShapeTrajectory;
use nereis::metrics::{CycleMeter, MetricsError, Scenario, gait_kind_name, run_to_steady};
use nereis::nalgebra::Vector2;
use nereis::se2::Pose;

use super::AppState;
use super::http::{ApiError, parse_json};
use super::queue::{ClientAddr, QueueError};
use crate::scenario;

pub use super::request::{MAX_CYCLES, MAX_LINKS, MAX_VIEW_CYCLES, SimRequest, ViewOptions};
use super::request::{RequestError, checked_view};

/// A refused request as a 400; the scenario's messages one line, its build errors explained.
pub(super) fn api_error(e: RequestError) -> ApiError {
    ApiError::bad(match e {
        RequestError::Invalid(e) => format!("scenario: {}", scenario::cut_message(&e.to_string())),
        RequestError::Build(e) => format!("scenario: {}", scenario::build_error(&e)),
        e => e.to_string(),
    })
}

/// Sets the flag when dropped: the page dropped the request (a newer slider value), or the
/// server gave up waiting.
struct CancelOnDrop(Arc<AtomicBool>);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

enum Stop {
    Cancelled,
    TimedOut {
        cycles: usize,
    },
    /// The closed loop's cap, at this simulated time (s).
    LoopTimedOut {
        time_s: f64,
    },
    Failed(String),
}

/// A model whose every step first checks the cancel flag and the deadline, so that the time
/// cap is overrun by at most one time step and a dropped request stops within one step
/// (not only between cycles); in a closed loop, by at most one control tick (at least 1 Hz). A tripped check is reported as
/// [`ChainError::InvalidOption`] `console time cap` and remembered in `tripped`.
struct Capped<'a, L: ?Sized> {
    inner: &'a mut L,
    cancel: &'a AtomicBool,
    deadline: Instant,
    /// `Some(true)`: cancelled; `Some(false)`: the deadline passed.
    tripped: Option<bool>,
    /// Check before every nominal step of `advance_to` (the steady-state cycles), or once
    /// before the model's own steps to the target (the closed loop's control ticks, whose
    /// steps then are the ones `nereis simulate` takes).
    per_step: bool,
}

impl<L: Locomotor + ?Sized> Capped<'_, L> {
    fn check(&mut self) -> Result<(), ChainError> {
        if self.cancel.load(Ordering::Relaxed) {
            self.tripped = Some(true);
        } else if Instant::now() > self.deadline {
            self.tripped = Some(false);
        }
        match self.tripped {
            None => Ok(()),
            Some(_) => Err(ChainError::InvalidOption {
                name: "console time cap",
                value: 0.0,
            }),
        }
    }

    /// The stop a failed call means: the cap or the cancellation when tripped.
    fn stop(&self, cycles: usize, e: &dyn std::fmt::Display) -> Stop {
        match self.tripped {
            Some(true) => Stop::Cancelled,
            Some(false) => Stop::TimedOut { cycles },
            None => Stop::Failed(e.to_string().replace('\n', " ")),
        }
    }
}

impl<L: Locomotor + ?Sized> Locomotor for Capped<'_, L> {
    fn step(&mut self) -> Result<(), ChainError> {
        self.check()?;
        self.inner.step()
    }
    fn advance_to(&mut self, t_end: f64) -> Result<(), ChainError> {
        if !self.per_step {
            // The model's own steps to `t_end` (a control tick), checked before.
            self.check()?;
            return self.inner.advance_to(t_end);
        }
        // One nominal step at a time, each checked.
        let h = self.inner.nominal_step();
        while self.inner.time() + h < t_end {
            self.check()?;
            let t = self.inner.time() + h;
            self.inner.advance_to(t)?;
        }
        self.check()?;
        self.inner.advance_to(t_end)
    }
    /// The model's own step (under error control, its controlled step), checked before: the
    /// steps the cycle meter integrates along are the ones `nereis simulate` takes.
    fn step_towards(&mut self, t_end: f64) -> Result<(), ChainError> {
        self.check()?;
        self.inner.step_towards(t_end)
    }
    /// The model's record (its tolerance turns on the cycle means' quadrature control).
    fn run_stats(&self) -> Option<RunStats> {
        self.inner.run_stats()
    }
    /// The model's relaxation time (the steady-state test counts the start's transient tail
    /// with it, as `nereis simulate` does).
    fn relaxation_time(&self) -> Option<f64> {
        self.inner.relaxation_time()
    }
    fn time(&self) -> f64 {
        self.inner.time()
    }
    fn nominal_step(&self) -> f64 {
        self.inner.nominal_step()
    }
    fn period(&self) -> Option<f64> {
        self.inner.period()
    }
    fn chain(&self) -> &Chain {
        self.inner.chain()
    }
    fn data(&self) -> &ChainData {
        self.inner.data()
    }
    fn pose(&self) -> Pose {
        self.inner.pose()
    }
    fn heading(&self) -> f64 {
        self.inner.heading()
    }
    fn centre_of_mass(&self) -> Vector2<f64> {
        self.inner.centre_of_mass()
    }
    fn link_pose(&self, i: usize) -> Option<Pose> {
        self.inner.link_pose(i)
    }
    fn link_force(&self, i: usize) -> Option<Vector2<f64>> {
        self.inner.link_force(i)
    }
    fn link_velocity(&self, i: usize) -> Option<Vector2<f64>> {
        self.inner.link_velocity(i)
    }
    fn joint_torques(&self, torques: &mut [f64]) -> Result<(), ChainError> {
        self.inner.joint_torques(torques)
    }
}

/// The closed loop commands the capped model as it would the model.
impl<P: Plant + ?Sized> Plant for Capped<'_, P> {
    fn apply(&mut self, command: &GaitCommand) -> Result<(), ControlError> {
        self.inner.apply(command)
    }
    fn sync_source(&mut self) -> Result<(), ControlError> {
        self.inner.sync_source()
    }
    fn time_scale(&self) -> f64 {
        self.inner.time_scale()
    }
    fn source_angles(&self, t: f64, out: &mut [f64]) -> Result<(), ControlError> {
        self.inner.source_angles(t, out)
    }
}

/// The closed loop of a scenario with `control` (the one `nereis simulate` runs: the same
/// model, online gait, sensor and controller, built by `crate::control::looping`, with the
/// same steps), every control tick checked against the cancel flag and the deadline; the path of the centre of mass at
/// every `stride`-th control tick (the last one included).
fn run_closed_loop(
    s: &Scenario,
    view: ViewOptions,
    cancel: &AtomicBool,
    deadline: Instant,
) -> Result<serde_json::Value, Stop> {
    let started = Instant::now();
    let fail = |e: &dyn std::fmt::Display| Stop::Failed(e.to_string().replace('\n', " "));
    let Some(control) = s.control.as_ref() else {
        return Err(Stop::Failed("no control section".into()));
    };
    let mut state = crate::control::looping(s).map_err(|e| fail(&e))?;
    let most_ticks = (control.max_time_s * control.rate_hz).ceil() + 1.0;
    let stride = ((most_ticks / view.path_points as f64).ceil() as u64).max(1);
    let mut model = Capped {
        inner: &mut *state.plant,
        cancel,
        deadline,
        tripped: None,
        per_step: false,
    };
    let (mut times, mut path) = (Vec::new(), Vec::new());
    let mut last = None;
    let mut k = 0u64;
    loop {
        let done = state
            .lp
            .tick(&mut model, |sensed| {
                if k.is_multiple_of(stride) {
                    times.push(sensed.time_s);
                    path.push([sensed.com_m.x, sensed.com_m.y]);
                    last = None;
                } else {
                    last = Some((sensed.time_s, [sensed.com_m.x, sensed.com_m.y]));
                }
                k += 1;
            })
            .map_err(|e| match model.stop(0, &e) {
                Stop::TimedOut { .. } => Stop::LoopTimedOut {
                    time_s: model.time(),
                },
                other => other,
            })?;
        if done {
            break;
        }
    }
    if let Some((t, p)) = last {
        times.push(t);
        path.push(p);
    }
    let summary = state.lp.summary(&model);
    let n = model.chain().link_count();
    let mut body = Vec::with_capacity(3 * n);
    for i in 0..n {
        let p = model
            .link_pose(i)
            .ok_or_else(|| Stop::Failed(format!("no link {i}")))?;
        body.extend([p.x(), p.y(), p.theta()]);
    }
    let body_length = model.chain().body_length();
    Ok(serde_json::json!({
        "closed_loop": true,
        "control": control.kind,
        "reached": summary.reached,
        "time_s": summary.time_s,
        "path_length_m": summary.path_length_m,
        "final_position_m": [summary.final_position_m.x, summary.final_position_m.y],
        "ticks": summary.ticks,
        "waypoints": control.waypoints,
        "arrival_radius_m": control.arrival_radius_m,
        "target_heading_deg": control.target_heading_deg,
        "path": { "times_s": times, "com_m": path, "every_ticks": stride },
        "body": body,
        "links": n,
        "link_length_m": body_length / n as f64,
        "link_width_m": link_width(s, n),
        "body_length_m": body_length,
        "law": s.substrate.label(),
        "gait": gait_kind_name(s.gait.kind),
        "model": s.simulation.model.name(),
        "elapsed_ms": started.elapsed().as_secs_f64() * 1e3,
    }))
}

fn link_width(s: &Scenario, n: usize) -> f64 {
    if s.robot.link.is_empty() {
        s.robot.width_m
    } else {
        s.robot.link.iter().map(|l| l.width_m).sum::<f64>() / n as f64
    }
}

/// Runs to the steady state (as `nereis::metrics::run_to_steady`, checking the flag and the
/// deadline between cycles), then samples `view.cycles` more cycles for the animation.
fn run(
    s: &Scenario,
    view: ViewOptions,
    cancel: &AtomicBool,
    deadline: Instant,
) -> Result<serde_json::Value, Stop> {
    let started = Instant::now();
    let fail = |e: &dyn std::fmt::Display| Stop::Failed(e.to_string().replace('\n', " "));
    // The `mean-axis` start runs a probe cycle before the model: cap and cancel it too.
    let mut probe_tripped = None;
    let (mut inner, wave) = s
        .build_probed(|probe, wave| {
            let mut capped = Capped {
                inner: probe,
                cancel,
                deadline,
                tripped: None,
                per_step: true,
            };
            let result = match CycleMeter::new(&capped, wave) {
                Ok(mut meter) => meter.cycle(&mut capped, 0).map(Some),
                Err(MetricsError::NoPeriod) => Ok(None),
                Err(e) => Err(e),
            };
            probe_tripped = capped.tripped;
            result
        })
        .map_err(|e| match probe_tripped {
            Some(true) => Stop::Cancelled,
            Some(false) => Stop::TimedOut { cycles: 0 },
            None => fail(&e),
        })?;
    let mut model = Capped {
        inner: inner.as_mut(),
        cancel,
        deadline,
        tripped: None,
        per_step: true,
    };
    let body_length = model.chain().body_length();
    // The library's steady-state search (one place for the test and its transient tail); the
    // capped model checks the flag and the deadline before every step.
    let t_start = model.time();
    let state = run_to_steady(&mut model, wave, &s.simulation.steady()).map_err(|e| {
        // Whole cycles run before the cap tripped.
        let period = model.period().unwrap_or(f64::INFINITY);
        let cycles = ((model.time() - t_start) / period).floor().max(0.0) as usize;
        model.stop(cycles, &e)
    })?;
    let (steady, cycles, last_change) = (state.steady, state.cycles, state.last_change);
    let check = |cycles: usize| {
        if cancel.load(Ordering::Relaxed) {
            Err(Stop::Cancelled)
        } else if Instant::now() > deadline {
            Err(Stop::TimedOut { cycles })
        } else {
            Ok(())
        }
    };
    let Some(m) = state.series.last().cloned() else {
        return Err(Stop::Failed("no cycle was simulated".into()));
    };

    // The animated cycles, continuing from the steady state.
    let n = model.chain().link_count();
    let period = m.period_s;
    let h = period / view.frames_per_cycle as f64;
    let t0 = model.time();
    let mut times = Vec::new();
    let mut poses = Vec::new();
    let frames = view.cycles * view.frames_per_cycle;
    for k in 0..=frames {
        if k > 0 {
            check(cycles)?;
            model
                .advance_to(t0 + k as f64 * h)
                .map_err(|e| model.stop(cycles, &e))?;
        }
        let mut frame = Vec::with_capacity(3 * n);
        for i in 0..n {
            let p = model
                .link_pose(i)
                .ok_or_else(|| Stop::Failed(format!("no link {i}")))?;
            frame.extend([p.x(), p.y(), p.theta()]);
        }
        times.push(model.time() - t0);
        poses.push(frame);
    }

    // One cycle of joint angles, from the gait itself.
    let gait = s.gait.trajectory(n).map_err(|e| fail(&e))?;
    let joints = gait.joint_count();
    let mut angles = vec![0.0; joints];
    let mut joint_times = Vec::new();
    let mut joint_angles = Vec::new();
    for j in 0..=view.joint_samples {
        let t = period * j as f64 / view.joint_samples as f64;
        gait.angles(t, &mut angles).map_err(|e| fail(&e))?;
        joint_times.push(t);
        joint_angles.push(angles.iter().map(|a| a.to_degrees()).collect::<Vec<_>>());
    }

    Ok(serde_json::json!({
        "metrics": crate::simulate::metrics_json(&m),
        "steady": steady,
        "cycles": cycles,
        "last_change": if last_change.is_finite() { serde_json::json!(last_change) } else { serde_json::Value::Null },
        "links": n,
        "link_length_m": body_length / n as f64,
        "link_width_m": link_width(s, n),
        "body_length_m": body_length,
        "law": s.substrate.label(),
        "gait": gait_kind_name(s.gait.kind),
        "model": s.simulation.model.name(),
        "frames": { "times_s": times, "poses": poses },
        "joints": { "times_s": joint_times, "angles_deg": joint_angles },
        "elapsed_ms": started.elapsed().as_secs_f64() * 1e3,
    }))
}

/// `POST /api/simulate`.
pub async fn simulate(
    State(state): State<Arc<AppState>>,
    client: Option<Extension<ClientAddr>>,
    headers: HeaderMap,
    body: Bytes,
) -> Result<Json<serde_json::Value>, ApiError> {
    let request: SimRequest = parse_json(&headers, &body)?;
    checked_view(&request.view).map_err(api_error)?;
    let scenario = super::request::checked_scenario(&request.scenario).map_err(api_error)?;
    let view = request.view;
    let closed_time = scenario.control.as_ref().map(|c| c.max_time_s);
    let client = client.map(|Extension(c)| c.0);
    let permit =
        state
            .sim_queue
            .acquire(client)
            .await
            .map_err(|QueueError::Full { max_waiting }| {
                ApiError::new(
                    StatusCode::SERVICE_UNAVAILABLE,
                    format!(
                        "{max_waiting} simulations are already waiting for the console; try again \
                     when one has finished"
                    ),
                )
            })?;
    let cancel = Arc::new(AtomicBool::new(false));
    let _guard = CancelOnDrop(cancel.clone());
    let timeout = state.sim_timeout;
    let deadline = Instant::now() + timeout;
    let task = tokio::task::spawn_blocking(move || {
        let _permit = permit;
        if scenario.control.is_some() {
            run_closed_loop(&scenario, view, &cancel, deadline)
        } else {
            run(&scenario, view, &cancel, deadline)
        }
    });
    // The blocking run stops itself at the deadline (checked before every step).
    let began = Instant::now();
    let too_long = |cycles: String| {
        ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            format!(
                "the simulation took longer than the console's cap of {:.1} s (stopped after \
                 {:.3} s, {cycles} cycles run); lower simulation.max_cycles, \
                 simulation.steps_per_cycle or robot.links",
                timeout.as_secs_f64(),
                began.elapsed().as_secs_f64()
            ),
        )
    };
    match tokio::time::timeout(timeout + Duration::from_secs(1), task).await {
        Ok(Ok(Ok(value))) => Ok(Json(value)),
        Ok(Ok(Err(Stop::TimedOut { cycles }))) => Err(too_long(cycles.to_string())),
        Ok(Ok(Err(Stop::LoopTimedOut { time_s }))) => Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            format!(
                "the closed loop took longer than the console's cap of {:.1} s (stopped at \
                 t = {time_s:.2} s of control.max_time_s = {} s); lower control.max_time_s or \
                 robot.links, or use simulation.model = \"quasi-static\"",
                timeout.as_secs_f64(),
                closed_time.unwrap_or(f64::NAN)
            ),
        )),
        // Cancelled only when this request was dropped (nobody reads the answer) or timed out.
        Ok(Ok(Err(Stop::Cancelled))) | Err(_) => Err(too_long("some".into())),
        Ok(Ok(Err(Stop::Failed(m)))) => Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            format!("the simulation failed: {m}"),
        )),
        Ok(Err(e)) => Err(ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("the simulation thread failed: {e}"),
        )),
    }
}
