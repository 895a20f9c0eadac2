//! Ctrl-C (and any other Python signal handler) in long GIL-free runs: the run calls
//! [`Signals::poll`] between steps; at most every [`POLL`] it attaches to the interpreter and runs
//! `PyErr_CheckSignals`, whose exception (`KeyboardInterrupt`) stops the run and is raised when
//! the run returns. Python runs signal handlers only on the main thread, so this is meant for
//! work done on the calling thread inside `Python::detach` (`Scenario.simulate`,
//! `Simulation.advance`), and checks only there (a run on another thread never waits for the
//! GIL); `nereis.sweep`, whose points run on worker threads, polls from its calling thread
//! instead.

use std::time::{Duration, Instant};

use nereis::dynamics::{Chain, ChainData, ChainError, Locomotor, RunStats};
use nereis::nalgebra::Vector2;
use nereis::se2::Pose;
use pyo3::prelude::*;

/// How often a run checks for signals (and how often `nereis.sweep` wakes to).
pub const POLL: Duration = Duration::from_millis(20);

/// The error a step returns once a signal handler raised (the handler's exception is kept in
/// [`Signals`] and replaces whatever error the run reports).
pub const INTERRUPTED: ChainError = ChainError::InvalidOption {
    name: "interrupted by a Python signal handler",
    value: 0.0,
};

/// The signal checks of one run.
pub struct Signals {
    /// Whether the run is on Python's main thread (the only one that runs signal handlers:
    /// elsewhere a check would only contend for the GIL).
    enabled: bool,
    last: Option<Instant>,
    raised: Option<PyErr>,
}

impl Signals {
    /// The checks of a run on the calling thread (none unless it is Python's main thread); the
    /// first [`poll`](Self::poll) checks.
    pub fn new(py: Python<'_>) -> Self {
        let main = || -> PyResult<bool> {
            let threading = py.import("threading")?;
            let main = threading.call_method0("main_thread")?.getattr("ident")?;
            let this = threading.call_method0("get_ident")?;
            main.eq(this)
        };
        Self {
            enabled: main().unwrap_or(true),
            last: None,
            raised: None,
        }
    }

    /// `Err(INTERRUPTED)` once a signal handler raised (now or at an earlier poll); checks at
    /// most every [`POLL`]. Call it without the GIL (it attaches for the check).
    pub fn poll(&mut self) -> Result<(), ChainError> {
        if self.raised.is_some() {
            return Err(INTERRUPTED);
        }
        if !self.enabled || self.last.is_some_and(|t| t.elapsed() < POLL) {
            return Ok(());
        }
        self.last = Some(Instant::now());
        match Python::attach(|py| py.check_signals()) {
            Ok(()) => Ok(()),
            Err(e) => {
                self.raised = Some(e);
                Err(INTERRUPTED)
            }
        }
    }

    /// The handler's exception if one raised, else `result` with its error made a `PyErr` by
    /// `error`.
    pub fn finish<T, E>(self, result: Result<T, E>, error: impl FnOnce(E) -> PyErr) -> PyResult<T> {
        match (self.raised, result) {
            (Some(e), _) => Err(e),
            (None, r) => r.map_err(error),
        }
    }
}

/// A model whose every step first polls [`Signals`]; otherwise the model itself (every call
/// forwarded unchanged, so a run on it takes the same steps and gives the same numbers).
pub struct Interruptible<'a, L: ?Sized> {
    /// The model.
    pub inner: &'a mut L,
    /// The run's signal checks.
    pub signals: &'a mut Signals,
}

impl<L: Locomotor + ?Sized> Locomotor for Interruptible<'_, L> {
    fn step(&mut self) -> Result<(), ChainError> {
        self.signals.poll()?;
        self.inner.step()
    }
    fn advance_to(&mut self, t_end: f64) -> Result<(), ChainError> {
        self.signals.poll()?;
        self.inner.advance_to(t_end)
    }
    fn step_towards(&mut self, t_end: f64) -> Result<(), ChainError> {
        self.signals.poll()?;
        self.inner.step_towards(t_end)
    }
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
