//! `nereis simulate --torques`: the joint torque and speed requirements of the steady cycle as a
//! table (their `simulate --json` keys are the library's `joint_requirements_json`), and the
//! servo tracking table.

use nereis::metrics::JointRequirements;

/// The table of `--torques`: one row per joint (the paper's numbering, 1-based).
pub(crate) fn print_table(j: &JointRequirements) -> Result<(), crate::CliError> {
    outln!("  joint torque requirements over the steady cycle:")?;
    outln!(
        "  {:>5} {:>14} {:>14} {:>16} {:>14} {:>14}",
        "joint",
        "peak tau N m",
        "rms tau N m",
        "peak speed rad/s",
        "peak power W",
        "mean power W"
    )?;
    for k in 0..j.joint_count() {
        outln!(
            "  {:>5} {:>14.6e} {:>14.6e} {:>16.4} {:>14.6e} {:>14.6e}",
            k + 1,
            j.peak_torque_n_m[k],
            j.rms_torque_n_m[k],
            j.peak_speed_rad_per_s[k],
            j.peak_power_w[k],
            j.mean_power_w[k]
        )?;
    }
    outln!(
        "  {:>5} {:>14.6e} {:>14} {:>16.4} {:>14} {:>14.6e}",
        "max",
        j.max_peak_torque_n_m(),
        "",
        j.max_peak_speed_rad_per_s(),
        "",
        j.net_power_w()
    )?;
    Ok(())
}

/// The servo table of a servo-driven scenario: one row per joint (1-based).
pub(crate) fn print_tracking(t: &nereis::servo::Tracking) -> Result<(), crate::CliError> {
    outln!("  servo tracking over the steady cycle:")?;
    outln!(
        "  {:>5} {:>15} {:>15} {:>14} {:>14}",
        "joint",
        "commanded deg",
        "realised deg",
        "phase lag deg",
        "limited frac"
    )?;
    for k in 0..t.commanded_amplitude_deg.len() {
        outln!(
            "  {:>5} {:>15.3} {:>15.3} {:>14.3} {:>14.3}",
            k + 1,
            t.commanded_amplitude_deg[k],
            t.realised_amplitude_deg[k],
            t.phase_lag_deg[k],
            t.torque_limited_fraction[k]
        )?;
    }
    Ok(())
}
