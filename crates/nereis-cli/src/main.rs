//! `nereis`: run undulatory-robot scenarios from TOML files, without writing Rust.
//!
//! A scenario file names the robot (`[robot]`), the substrate (`[substrate]`: a preset or one
//! law per direction), the gait (`[gait]`) and the simulation (`[simulation]`); see the README
//! for the format. Built on the public API of the `nereis` facade only (`nereis::metrics` for
//! scenarios, steady-state metrics and sweep rows, `nereis::friction` for laws and presets,
//! `nereis::pololu` for servo streaming).
//!
//! # Subcommands
//! * `nereis simulate SCENARIO.toml [--json] [--trajectory FILE.csv]`: runs whole gait cycles
//!   from rest to the steady state and prints the steady cycle's metrics (stride, velocity,
//!   power, efficiency `k S_L / P` (weight times stride over work, not a fraction), head-link
//!   force, heading change and lateral displacement per cycle);
//!   `--json` prints exactly one JSON object; `--trajectory` writes the start and every step of the
//!   whole run (time, central-link pose, every link's centre; `--sample-hz HZ` for rows at a
//!   set rate, `--max-rows N` the bound refused before writing, default 200,000); `--torques` adds a table of each
//!   joint's peak and RMS torque, peak speed and power (in `--json` always, as `joint_*` arrays).
//! * `nereis sweep SCENARIO.toml --vary KEY=START:STOP:COUNT [--vary ...] --out FILE.csv
//!   [--shard K/N] [--resume [--retry-failed]] [--threads N]`: a grid over any numeric key of the
//!   file (array entries too: `robot.link[0].mass_kg`), run in parallel by the library's sweep
//!   engine, each finished point appended to the CSV at once (so `--resume` continues a killed
//!   sweep; the fingerprint every row carries refuses a resume with another scenario or grid,
//!   and a lock on the file refuses a second sweep of it while one runs), shards being
//!   contiguous blocks of points that concatenate to the whole.
//! * `nereis schema`: prints the JSON Schema of scenario files.
//! * `nereis stream SCENARIO.toml (--capture FILE | --port PATH) [--protocol P]
//!   [--calibration FILE.toml] [--seconds S] [--rate HZ]`: sends the scenario's gait to a Pololu
//!   servo controller, or records the exact bytes into a capture file (a dry run, unpaced).
//! * `nereis console [SCENARIO.toml] [--port PATH] [--listen 127.0.0.1:PORT]`: serves the gait
//!   console, a local web page to tune the gaits on a simulated robot and stream them to the
//!   servos (loopback only unless `--allow-remote`).
//! * `nereis presets [--json]`: lists the substrate presets and their parameters.
//!
//! # Exit status
//! 0 on success; 2 for a user mistake (bad arguments, a missing, malformed or out-of-range
//! scenario file, an unknown key), with a one-line message naming the file and the key; 1 when
//! a simulation fails at run time (or standard output cannot be written: a full disk); 141 (as
//! if killed by SIGPIPE, without a message) when standard output is a pipe whose reader has
//! gone, as in `nereis schema | head -c 10`.

#![deny(missing_docs)]

#[macro_use]
mod files;

mod console;
mod control;
mod identify;
mod keypath;
mod optimize;
mod presets;
mod scenario;
mod simulate;
mod stream;
mod sweep;
mod torques;

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// What went wrong, and whose fault it is (the exit status).
#[derive(Debug)]
pub enum CliError {
    /// A user mistake: exit status 2.
    User(String),
    /// A failure at run time: exit status 1.
    Run(String),
    /// Standard output was a pipe whose reader has gone (`nereis schema | head`): the command
    /// ends quietly, with the conventional status 141 (128 + SIGPIPE).
    ClosedPipe,
}

impl CliError {
    /// A user mistake (exit 2).
    pub fn user(message: impl Into<String>) -> Self {
        CliError::User(message.into())
    }
    /// A run-time failure (exit 1).
    pub fn run(message: impl Into<String>) -> Self {
        CliError::Run(message.into())
    }
}

/// Scenario files in, metrics and trajectories out.
#[derive(Debug, Parser)]
#[command(name = "nereis", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run a scenario to the steady state and print its metrics.
    Simulate {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// Print exactly one JSON object on stdout.
        #[arg(long)]
        json: bool,
        /// Write the run's trajectory (time, pose, link centres) to this CSV file: a row at the
        /// start and one after every step the run took (under error control the steps it
        /// chose), or with --sample-hz rows at that rate. A [control] run writes one row per
        /// control tick.
        #[arg(long, value_name = "FILE.csv")]
        trajectory: Option<PathBuf>,
        /// With --trajectory: rows at t = k / HZ instead of one a step (the model lands on
        /// each sample time with advance_to, so under error control its steps are cut there
        /// and the trajectory's run is not step for step the measured one).
        #[arg(long, value_name = "HZ", requires = "trajectory")]
        sample_hz: Option<f64>,
        /// With --trajectory: refuse, before writing anything, a trajectory of more than N
        /// rows (each row 4 + 2 x links numbers, some 500 bytes for 11 links).
        #[arg(
            long,
            value_name = "N",
            default_value_t = nereis::metrics::DEFAULT_MAX_TRAJECTORY_ROWS,
            requires = "trajectory"
        )]
        max_rows: u64,
        /// Re-run at 10x tighter accuracy and report each metric's difference.
        #[arg(long)]
        verify: bool,
        /// Also print each joint's peak and RMS torque, peak speed and power over the steady
        /// cycle (always in `--json`).
        #[arg(long)]
        torques: bool,
    },
    /// Run a grid of scenarios over numeric keys, in parallel, into a CSV file.
    Sweep {
        /// The base scenario file (TOML).
        scenario: PathBuf,
        /// KEY=START:STOP:COUNT (evenly spaced, inclusive) or KEY=V1,V2,... (outermost first).
        #[arg(long = "vary", value_name = "KEY=START:STOP:COUNT", required = true)]
        vary: Vec<String>,
        /// The results file (CSV, one row per grid point).
        #[arg(long, value_name = "FILE.csv")]
        out: PathBuf,
        /// Run only shard K of N (0-based K: 0 <= K < N), a contiguous block of points.
        #[arg(long, value_name = "K/N")]
        shard: Option<String>,
        /// Keep the points already in the output file and run only the missing ones (every
        /// row's fingerprint must match this scenario and grid).
        #[arg(long)]
        resume: bool,
        /// With --resume: also rerun the points whose rows are errors.
        #[arg(long)]
        retry_failed: bool,
        /// Worker threads (default: one per core; at most one per core and one per point).
        #[arg(long, value_name = "N")]
        threads: Option<usize>,
    },
    /// Stream the scenario's gait to a servo controller (or a capture file).
    Stream(stream::StreamArgs),
    /// Serve the gait console, a local web page (simulation and servo streaming).
    Console(console::ConsoleArgs),
    /// Print the JSON Schema of scenario files (for editors' completion and checking).
    Schema,
    /// Search a box of scenario keys for the fastest or most efficient gait.
    Optimize(optimize::OptimizeArgs),
    /// Fit substrate parameters to tracked robot runs (least squares, confidence intervals).
    Identify(identify::IdentifyArgs),
    /// List the substrate presets and their parameters.
    Presets {
        /// Print a JSON array instead of text.
        #[arg(long)]
        json: bool,
    },
}

fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Simulate {
            scenario,
            json,
            trajectory,
            sample_hz,
            max_rows,
            verify,
            torques,
        } => simulate::run(
            &scenario,
            json,
            trajectory.as_deref(),
            &simulate::TrajectoryOptions {
                sample_hz,
                max_rows,
            },
            verify,
            torques,
        ),
        Command::Sweep {
            scenario,
            vary,
            out,
            shard,
            resume,
            retry_failed,
            threads,
        } => sweep::run(&sweep::SweepArgs {
            scenario,
            vary,
            out,
            shard,
            resume,
            retry_failed,
            threads,
        }),
        Command::Schema => {
            let schema = serde_json::to_string_pretty(&nereis::metrics::json_schema())
                .map_err(|e| CliError::run(e.to_string()))?;
            outln!("{schema}")
        }
        Command::Stream(args) => stream::run(&args),
        Command::Console(args) => console::run(&args),
        Command::Optimize(args) => optimize::run(&args),
        Command::Identify(args) => identify::run(&args),
        Command::Presets { json } => presets::run(json),
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // Help and version go to stdout with status 0; usage errors exit 2.
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    // Whatever is still buffered is written (and its failure reported) before the status.
    let result = run(cli).and_then(|()| files::flush_stdout());
    let (message, status) = match result {
        Ok(()) => return ExitCode::SUCCESS,
        Err(CliError::ClosedPipe) => return ExitCode::from(141),
        Err(CliError::User(m)) => (m, 2),
        Err(CliError::Run(m)) => (m, 1),
    };
    // A failing stderr (`2>/dev/full`) must not panic either: the status still tells.
    let _ = writeln!(
        std::io::stderr(),
        "nereis: error: {}",
        scenario::cut_message(&message)
    );
    ExitCode::from(status)
}
