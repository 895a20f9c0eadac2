//! Events per cycle of exact stick-slip ([`StickSlip::Exact`]): the number an event-driven
//! integrator (model page §9: a high-order smooth method between events, each event located to
//! the tolerance) would have to locate. On the steady cycle 4 (t = 3T..4T from rest) of a
//! forward gait with one wavelength on the body, with fixed exact steps at several steps per
//! cycle (to see the counts converge), it counts per cycle, each link velocity component
//! separately (tangential T, normal N):
//!
//! - raw onsets: a component joining the stuck set (held at exactly zero velocity) between two
//!   steps;
//! - one-step sticks: stuck at one step end only, split into those across which the velocity
//!   reversed and those after which it kept its sign. A reversing one is the fixed step landing
//!   near zero during a slip reversal (it happens with a probability that does not shrink with
//!   the step), so it counts as a reversal, not as a stick;
//! - onsets and break-aways of the sticks of two steps or more (the break-away is where the
//!   multiplier reached its bound), and the shortest of these sticks and the number shorter than
//!   1e-3 T;
//! - slip reversals: a component sliding at both ends of a step whose velocity changed sign, plus
//!   the reversing one-step sticks. The friction force jumps there, so a smooth method must stop
//!   too;
//! - event instants: steps at which any of these happened (events within one step are located
//!   once);
//! - mode intervals: intervals of constant stuck set (one-step sticks left out), with the cycle
//!   taken as periodic (the last interval wraps onto the first); the number of distinct stuck sets;
//!   the longest and shortest interval; the largest number of components stuck at once; and the
//!   fraction of the cycle with any component stuck.
//!
//! Cases: the 11-link robot (A 30 deg, f 1 Hz) and, off the paper's grid, A 15 deg f 0.5 Hz and
//! the validation grid's 21-link robot of the same length and mass (A 30 deg, f 1 Hz), each on
//! Coulomb 0.44/0.22 (as in `benches/dynamics.rs`) and on fine sand (the paper's preset, blades
//! transverse). The crate page's exact-stick section has the table's figures and the arithmetic
//! of an event-driven method's floor.
//!
//! `cargo run --release -p chain-dynamics --example exact_stick_events [STEPS...]` (default
//! 12800 51200 204800 steps per cycle, about 15 s of CPU). `-- --case NAME` runs only the cases
//! whose name contains NAME. The counts are of a fixed-step solution: an event is seen at the end
//! of the step that contains it, and a mode shorter than a step is missed or merged.

use std::collections::HashSet;

use chain_dynamics::*;
use gaits::{PaperGait, one_wavelength_phase_lag};
use lie_se2::Pose;
use resistive_friction::{ContactLaw, Preset};

/// One robot and gait.
struct Case {
    name: &'static str,
    chain: Chain,
    amplitude_deg: f64,
    frequency_hz: f64,
}

/// The event counts of one cycle.
#[derive(Debug, Default)]
struct Events {
    /// Raw changes of the stuck set between steps, every component counted: onsets.
    raw_onsets: u32,
    /// One-step sticks (stuck at exactly one step end) across which the velocity reversed, and
    /// those after which it kept its sign.
    one_step: [u32; 2],
    /// Stick onsets and break-aways of sticks of two steps or more, tangential and normal.
    onsets: [u32; 2],
    break_aways: [u32; 2],
    /// Sign changes of a sliding component between two steps, tangential and normal, plus the
    /// one-step sticks with a reversal.
    reversals: [u32; 2],
    /// The shortest stick of two steps or more, and the number shorter than 1e-3 T.
    shortest_stick: f64,
    short_sticks: u32,
    /// Steps at which an event (onset, break-away, reversal, one-step stick) was seen.
    event_instants: u32,
    /// Steps at which the stuck set without one-step sticks changed.
    changes: u32,
    distinct_sets: usize,
    longest: f64,
    shortest: f64,
    max_stuck: usize,
    stuck_fraction: f64,
}

/// The stuck set as a bit set over the `2 N` components (`2 i` tangential, `2 i + 1` normal).
fn stuck_set(sim: &Simulation<PaperGait>) -> u128 {
    let mut set = 0u128;
    for i in 0..sim.chain().link_count() {
        let [t, n] = sim.stuck(i).expect("exact mode, link in range");
        set |= (u128::from(t) << (2 * i)) | (u128::from(n) << (2 * i + 1));
    }
    set
}

/// The components with a positive velocity in their link's frame (`v_T`, `v_N`), as a bit set.
fn positive_set(sim: &Simulation<PaperGait>) -> u128 {
    let mut set = 0u128;
    for i in 0..sim.chain().link_count() {
        let v = sim.link_velocity(i).expect("link in range");
        let pose = sim.link_pose(i).expect("link in range");
        let (c, s) = (pose.cos(), pose.sin());
        let (vt, vn) = (c * v.x + s * v.y, -s * v.x + c * v.y);
        set |= (u128::from(vt > 0.0) << (2 * i)) | (u128::from(vn > 0.0) << (2 * i + 1));
    }
    set
}

fn bit(set: u128, j: usize) -> bool {
    set >> j & 1 == 1
}

fn count(case: &Case, law: ContactLaw, steps: usize) -> Result<Events, ChainError> {
    let n = case.chain.link_count();
    let env = Environment::uniform(&case.chain, law)?;
    let gait = PaperGait::forward_deg(
        n,
        case.amplitude_deg,
        case.frequency_hz,
        one_wavelength_phase_lag(n),
    )?;
    let mut sim = Simulation::new(
        case.chain.clone(),
        env,
        gait,
        Accuracy::fixed_steps_per_cycle(steps),
        Pose::identity(),
        InitialVelocity::Rest,
    )?
    .with_stick_slip(StickSlip::Exact)?;
    let period = 1.0 / case.frequency_hz;
    // Record a quarter cycle either side of cycle 4, so that sticks across its ends are whole.
    let (start, end) = (3.0 * period, 4.0 * period);
    sim.advance_to(start - 0.25 * period)?;
    let (mut times, mut stuck, mut positive) = (Vec::new(), Vec::new(), Vec::new());
    loop {
        times.push(sim.time());
        stuck.push(stuck_set(&sim));
        positive.push(positive_set(&sim));
        if sim.time() >= end + 0.25 * period - 1e-9 * period {
            break;
        }
        sim.step_towards(end + 0.25 * period)?;
    }
    let in_cycle = |k: usize| times[k] > start + 1e-9 * period && times[k] <= end + 1e-9 * period;
    let mut ev = Events {
        shortest_stick: f64::INFINITY,
        ..Events::default()
    };
    let mut event_at = vec![false; times.len()];
    // Sticks of two steps or more: the stuck sets without the one-step sticks.
    let mut held = stuck.clone();
    for j in 0..2 * n {
        let mut k = 1;
        while k < times.len() {
            let (was, is) = (bit(stuck[k - 1], j), bit(stuck[k], j));
            if in_cycle(k) && !was && is {
                ev.raw_onsets += 1;
            }
            if !was && !is && bit(positive[k - 1], j) != bit(positive[k], j) && in_cycle(k) {
                ev.reversals[j % 2] += 1;
                event_at[k] = true;
            }
            if !was && is {
                // A stick starting at step k: find its end.
                let mut e = k;
                while e < times.len() && bit(stuck[e], j) {
                    e += 1;
                }
                if e == k + 1 && e < times.len() {
                    held[k] &= !(1u128 << j);
                    if in_cycle(k) {
                        let reversed = bit(positive[k - 1], j) != bit(positive[e], j);
                        ev.one_step[usize::from(!reversed)] += 1;
                        if reversed {
                            ev.reversals[j % 2] += 1;
                        }
                        event_at[k] = true;
                    }
                } else {
                    if in_cycle(k) {
                        ev.onsets[j % 2] += 1;
                        event_at[k] = true;
                        if e < times.len() {
                            let d = times[e] - times[k];
                            ev.shortest_stick = ev.shortest_stick.min(d);
                            if d < 1e-3 * period {
                                ev.short_sticks += 1;
                            }
                        }
                    }
                    if e < times.len() && in_cycle(e) {
                        ev.break_aways[j % 2] += 1;
                        event_at[e] = true;
                    }
                }
                k = e.max(k + 1);
                continue;
            }
            k += 1;
        }
    }
    let mut sets = HashSet::new();
    let mut change_times = Vec::new();
    let mut stuck_time = 0.0;
    for k in 1..times.len() {
        if !in_cycle(k) {
            continue;
        }
        sets.insert(held[k]);
        ev.max_stuck = ev.max_stuck.max(held[k].count_ones() as usize);
        if held[k] != held[k - 1] {
            ev.changes += 1;
            change_times.push(times[k]);
        }
        if held[k] != 0 {
            stuck_time += times[k] - times[k - 1];
        }
        if event_at[k] {
            ev.event_instants += 1;
        }
    }
    ev.distinct_sets = sets.len();
    ev.stuck_fraction = stuck_time / period;
    // Mode durations on the periodic cycle: between consecutive changes, the last wrapping onto
    // the first (one mode of the whole period if nothing changed).
    let mut durations: Vec<f64> = change_times.windows(2).map(|w| w[1] - w[0]).collect();
    if let (Some(first), Some(last)) = (change_times.first(), change_times.last()) {
        durations.push(period - (last - first));
    } else {
        durations.push(period);
    }
    ev.longest = durations.iter().copied().fold(0.0, f64::max);
    ev.shortest = durations.iter().copied().fold(f64::INFINITY, f64::min);
    Ok(ev)
}

fn main() -> Result<(), ChainError> {
    let mut args = std::env::args().skip(1).peekable();
    let mut only: Option<String> = None;
    let mut step_counts: Vec<usize> = Vec::new();
    while let Some(a) = args.next() {
        if a == "--case" {
            only = args.next();
        } else if let Ok(s) = a.parse() {
            step_counts.push(s);
        } else {
            eprintln!("usage: exact_stick_events [--case NAME] [STEPS_PER_CYCLE...]");
            std::process::exit(2);
        }
    }
    if step_counts.is_empty() {
        step_counts = vec![12800, 51200, 204800];
    }
    let paper = Chain::prototype_11_link();
    // The validation grid's 21-link robot (`examples/accuracy_grid.rs`): the paper's length and
    // mass in 21 plates of width 0.6 times their length.
    let length21 = 0.035 * 11.0 / 21.0;
    let link21 = Chain::uniform(
        21,
        Link::plate(length21, 0.6 * length21, 0.033 * 11.0 / 21.0)?,
    )?;
    let cases = [
        Case {
            name: "11 links A 30 f 1",
            chain: paper.clone(),
            amplitude_deg: 30.0,
            frequency_hz: 1.0,
        },
        Case {
            name: "11 links A 15 f 0.5",
            chain: paper,
            amplitude_deg: 15.0,
            frequency_hz: 0.5,
        },
        Case {
            name: "21 links A 30 f 1",
            chain: link21,
            amplitude_deg: 30.0,
            frequency_hz: 1.0,
        },
    ];
    let laws = [
        ("Coulomb 0.44/0.22", ContactLaw::coulomb_box(0.44, 0.22)?),
        (
            "fine sand",
            Preset::FineSandSingleBladeTransverse.contact_law(),
        ),
    ];
    println!(
        "| case | law | steps/cycle | raw onsets | one-step sticks (reversing + not) | onsets T+N | break-aways T+N | slip reversals T+N | event instants | mode intervals | distinct stuck sets | longest mode (T) | shortest mode (T) | shortest stick (T) | sticks < 1e-3 T | max stuck | cycle with any stuck |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for case in &cases {
        if only.as_deref().is_some_and(|o| !case.name.contains(o)) {
            continue;
        }
        for (law_name, law) in &laws {
            for &steps in &step_counts {
                let period = 1.0 / case.frequency_hz;
                match count(case, *law, steps) {
                    Ok(e) => println!(
                        "| {} | {law_name} | {steps} | {} | {}+{} | {}+{} | {}+{} | {}+{} | {} | {} | {} | {:.3} | {:.2e} | {:.2e} | {} | {} | {:.2} |",
                        case.name,
                        e.raw_onsets,
                        e.one_step[0],
                        e.one_step[1],
                        e.onsets[0],
                        e.onsets[1],
                        e.break_aways[0],
                        e.break_aways[1],
                        e.reversals[0],
                        e.reversals[1],
                        e.event_instants,
                        e.changes.max(1),
                        e.distinct_sets,
                        e.longest / period,
                        e.shortest / period,
                        e.shortest_stick / period,
                        e.short_sticks,
                        e.max_stuck,
                        e.stuck_fraction,
                    ),
                    Err(err) => {
                        println!("| {} | {law_name} | {steps} | failed: {err} |", case.name)
                    }
                }
            }
        }
    }
    Ok(())
}
