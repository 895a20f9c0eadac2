"""Scenario.from_file / from_dict / simulate against the `nereis` command's JSON and CSV."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

import nereis
from conftest import PAIRS, cli_json, run_cli


@pytest.mark.parametrize("name", sorted(PAIRS))
def test_simulate_equals_the_cli_json(name: str) -> None:
    cli_file, twin = PAIRS[name]
    expected = cli_json(cli_file)
    result = nereis.Scenario.from_file(twin).simulate()
    # Same library code on both sides, so the numbers agree to the last bit.
    assert result.to_dict() == expected
    # Every JSON key is an attribute of the same value.
    for key, value in expected.items():
        got = getattr(result, key)
        assert (list(got) if isinstance(got, tuple) else got) == value, key


def test_result_obeys_its_definitions() -> None:
    r = nereis.Scenario.from_file(PAIRS["viscous-ratio2"][1]).simulate()
    # velocity = f S_L; m/h = 3600 m/s; body length = 5 x 35 mm; efficiency = m N g S_L / (T P).
    assert r.velocity_m_per_s == pytest.approx(r.stride_m / r.period_s, rel=1e-12)
    assert r.velocity_m_per_h == pytest.approx(3600 * r.velocity_m_per_s, rel=1e-12)
    assert r.stride_body_lengths == pytest.approx(r.stride_m / (5 * 0.035), rel=1e-12)
    k = 0.033 * 5 * 9.81 / r.period_s
    assert r.efficiency == pytest.approx(k * r.stride_m / r.power_w, rel=1e-12)
    assert r.stride_m > 0  # c_T > c_N: polychaete-like
    assert r.steady and r.trajectory is None


def test_paper_viscous_stride() -> None:
    # The 11-link robot, c_T = 2 c_N = 0.44 kg/s, A = 30 deg, f = 1 Hz: 46.3 mm per cycle
    # (the library's reference value, measured at 8x the steps) within 0.5 mm.
    s = nereis.Scenario.from_dict(
        {"law": {"kind": "viscous", "c_t": 0.44, "c_n": 0.22}, "gait": {"amplitude_deg": 30.0}}
    )
    assert s.simulate().stride_m == pytest.approx(0.0463, abs=5e-4)
    eel = nereis.Scenario.from_dict(
        {"law": {"kind": "viscous", "c_t": 0.22, "c_n": 0.44}, "gait": {"amplitude_deg": 30.0}}
    )
    assert eel.simulate().stride_m == pytest.approx(-0.0584, abs=5e-4)


def test_trajectory_equals_the_cli_csv(tmp_path: Path) -> None:
    cli_file, twin = PAIRS["viscous-ratio2"]
    out = tmp_path / "traj.csv"
    run_cli("simulate", str(cli_file), "--trajectory", str(out))
    with out.open() as f:
        rows = list(csv.reader(f))
    header, data = rows[0], np.array(rows[1:], dtype=np.float64)
    r = nereis.Scenario.from_file(twin).simulate(trajectory=True)
    t = r.trajectory
    assert t is not None
    n = r.links
    steps = data.shape[0]
    assert t.time_s.shape == (steps,) and t.time_s.dtype == np.float64
    assert t.pose.shape == (steps, 3) and t.pose.dtype == np.float64
    assert t.link_centres_m.shape == (steps, n, 2) and t.link_centres_m.dtype == np.float64
    assert header[:4] == ["time_s", "x_m", "y_m", "theta_rad"]
    assert np.array_equal(t.time_s, data[:, 0])
    assert np.array_equal(t.pose, data[:, 1:4])
    assert np.array_equal(t.link_centres_m.reshape(steps, 2 * n), data[:, 4:])
    # One sample at t = 0 and every step of every cycle.
    assert t.time_s[0] == 0.0
    assert t.time_s[-1] == pytest.approx(r.cycles * r.period_s, rel=1e-12)
    # The last cycle's centre-of-mass displacement is the measured one (equal link masses:
    # the centre of mass is the mean of the link centres).
    per_cycle = (steps - 1) // r.cycles
    com = t.link_centres_m.mean(axis=1)
    d = com[-1] - com[-1 - per_cycle]
    assert d == pytest.approx(np.array(r.displacement_m), abs=1e-12)


def test_to_dict_round_trips_and_fills_defaults() -> None:
    s = nereis.Scenario.from_dict({"gait": {"amplitude_deg": 20.0}})
    d = s.to_dict()
    assert d["robot"] == {
        "links": 11,
        "link_length_m": 0.035,
        "link_width_m": 0.022,
        "link_mass_kg": 0.033,
    }
    assert d["law"] == {"kind": "viscous", "c_t": 0.22, "c_n": 0.22}
    assert nereis.Scenario.from_dict(d) == s


def test_help_states_units() -> None:
    doc = nereis.Scenario.__doc__ or ""
    for unit in ("m", "kg", "kg/s", "deg", "Hz", "rad"):
        assert unit in doc
    assert "W" in (nereis.SimulationResult.__doc__ or "")
    assert "(s)" in (nereis.Trajectory.__doc__ or "")


@pytest.mark.parametrize(
    "bad, key",
    [
        ({"gait": {"amplitude_deg": 30.0}, "robot": {"lenght_m": 0.1}}, "robot"),
        ({"gait": {"amplitude_deg": 30.0, "frequency": 1.0}}, "gait"),
        ({"gait": {"amplitude_deg": "thirty"}}, "gait.amplitude_deg"),
        ({"law": {"kind": "viscous", "c_t": 0.2}, "gait": {"amplitude_deg": 30.0}}, "law"),
        ({"robot": {"links": 1}, "gait": {"amplitude_deg": 30.0}}, "key robot: a chain needs at least 2 links"),
        ({"gait": {"amplitude_deg": -5.0}}, "key gait: amplitude"),
        ({"law": {"kind": "preset", "name": "mud"}, "gait": {"amplitude_deg": 30.0}}, "key law: unknown preset `mud`"),
        ({"law": {"kind": "viscous", "c_t": -1.0, "c_n": 0.2}, "gait": {"amplitude_deg": 30.0}}, "key law"),
        ({"steady": {"max_cycles": 0}, "gait": {"amplitude_deg": 30.0}}, "key steady.max_cycles"),
        (
            {"law": {"kind": "preset", "name": "fine-sand-single-blade-transverse"},
             "model": "quasi-static", "gait": {"amplitude_deg": 30.0}},
            "key model",
        ),
        ({}, "gait"),
    ],
)
def test_bad_input_raises_value_error_naming_the_key(bad: dict, key: str) -> None:
    with pytest.raises(ValueError) as e:
        nereis.Scenario.from_dict(bad)
    assert key in str(e.value)


def test_bad_files(tmp_path: Path) -> None:
    f = tmp_path / "bad.toml"
    f.write_text('[gait]\namplitude_deg = 30.0\n[robot]\nlinks = "many"\n')
    with pytest.raises(ValueError, match=r"bad\.toml.*robot\.links"):
        nereis.Scenario.from_file(f)
    f.write_text("[gait\n")
    with pytest.raises(ValueError, match=r"bad\.toml.*line 1"):
        nereis.Scenario.from_file(f)
    with pytest.raises(OSError, match="missing.toml"):
        nereis.Scenario.from_file(tmp_path / "missing.toml")


def test_an_unsteady_run_says_so() -> None:
    s = nereis.Scenario.from_dict(
        {"gait": {"amplitude_deg": 30.0}, "steady": {"max_cycles": 2, "min_cycles": 1}}
    )
    r = s.simulate()
    assert not r.steady and r.cycles == 2 and math.isfinite(r.stride_m)
