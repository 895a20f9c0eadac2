"""Scenario.from_file / from_dict / simulate against the `nereis` command's JSON and CSV."""

from __future__ import annotations

import ast
import csv
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import nereis
from conftest import FILES, cli_error, cli_json, coulomb, interrupted, run_cli, viscous

STUBS = Path(__file__).resolve().parents[1] / "python" / "nereis" / "_nereis.pyi"


@pytest.mark.parametrize("name", sorted(FILES))
def test_simulate_equals_the_cli_json(name: str) -> None:
    path = FILES[name]
    expected = cli_json(path)
    result = nereis.Scenario.from_file(path).simulate()
    # The same library code on both sides (one function makes the object), so the numbers
    # agree to the last bit.
    assert result.to_dict() == expected
    # Every JSON key is an attribute of the same value.
    for key, value in expected.items():
        assert getattr(result, key) == value, key
    assert set(expected) <= set(dir(result))


def stub_attributes(cls: str) -> set[str]:
    tree = ast.parse(STUBS.read_text())
    for node in tree.body:
        if isinstance(node, ast.ClassDef) and node.name == cls:
            names = set()
            for item in node.body:
                if isinstance(item, ast.FunctionDef) and any(
                    isinstance(d, ast.Name) and d.id == "property" for d in item.decorator_list
                ):
                    names.add(item.name)
            return names
    raise AssertionError(f"no class {cls} in the stubs")


def test_the_stubs_name_every_json_key() -> None:
    # The stubs are written by hand: this catches a key the command adds (or renames).
    keys = set(cli_json(FILES["coulomb-turning"]))
    # Present for servo-driven scenarios only ([actuators] model = "servo").
    servo = {
        "commanded_amplitude_deg",
        "realised_amplitude_deg",
        "phase_lag_deg",
        "torque_limited_fraction",
    }
    assert servo.isdisjoint(keys)
    assert stub_attributes("SimulationResult") == keys | servo | {"trajectory"}


def test_result_obeys_its_definitions() -> None:
    r = nereis.Scenario.from_file(FILES["viscous-ratio2"]).simulate()
    # velocity = f S_L; m/h = 3600 m/s; body length = 5 x 35 mm; efficiency = m N g S_L / (T P).
    assert r.velocity_m_per_s == pytest.approx(r.stride_m / r.period_s, rel=1e-12)
    assert r.velocity_m_per_h == pytest.approx(3600 * r.velocity_m_per_s, rel=1e-12)
    assert r.stride_body_lengths == pytest.approx(r.stride_m / (5 * 0.035), rel=1e-12)
    k = 0.033 * 5 * 9.81 / r.period_s
    assert r.efficiency == pytest.approx(k * r.stride_m / r.power_w, rel=1e-12)
    assert r.stride_m > 0  # c_T > c_N: polychaete-like
    assert r.steady and r.trajectory is None
    with pytest.raises(AttributeError, match="stride"):
        r.stride  # noqa: B018


def test_paper_viscous_stride() -> None:
    # The 11-link robot, c_T = 2 c_N = 0.44 kg/s, A = 30 deg, f = 1 Hz: 46.3 mm per cycle
    # (the library's reference value, measured at 8x the steps) within 0.5 mm; the eel-like
    # mirror c_N = 2 c_T moves backwards, -58.4 mm.
    s = nereis.Scenario.from_dict({"substrate": viscous(0.44, 0.22), "gait": {"amplitude_deg": 30.0}})
    assert s.simulate().stride_m == pytest.approx(0.0463, abs=5e-4)
    eel = nereis.Scenario.from_dict({"substrate": viscous(0.22, 0.44), "gait": {"amplitude_deg": 30.0}})
    assert eel.simulate().stride_m == pytest.approx(-0.0584, abs=5e-4)


def test_trajectory_equals_the_cli_csv(tmp_path: Path) -> None:
    path = FILES["viscous-ratio2"]
    out = tmp_path / "traj.csv"
    run_cli("simulate", str(path), "--trajectory", str(out))
    with out.open() as f:
        rows = list(csv.reader(f))
    header, data = rows[0], np.array(rows[1:], dtype=np.float64)
    r = nereis.Scenario.from_file(path).simulate(trajectory=True)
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


REQUIRED = {"substrate": viscous(0.22, 0.22), "gait": {"amplitude_deg": 30.0}}
TOML_REQUIRED = '[substrate]\npreset = "fine-sand-single-blade-transverse"\n[gait]\namplitude_deg = 30.0\n'


def with_required(d: dict[str, Any]) -> dict[str, Any]:
    """`d` over the two required tables (a table of `d` replaces the default one whole)."""
    return {**REQUIRED, **d}


def test_to_dict_round_trips_and_fills_defaults() -> None:
    s = nereis.Scenario.from_dict({"substrate": viscous(0.22, 0.22), "gait": {"amplitude_deg": 20.0}})
    d = s.to_dict()
    assert d["robot"]["links"] == 11
    assert d["robot"]["length_m"] == 0.035 and d["robot"]["mass_kg"] == 0.033
    assert d["substrate"]["tangential"] == {"law": "viscous", "c": 0.22}
    assert d["simulation"]["model"] == "dynamic"
    assert nereis.Scenario.from_dict(d) == s
    assert nereis.Scenario.from_file(FILES["fine-sand"]) == nereis.Scenario.from_dict(
        nereis.Scenario.from_file(FILES["fine-sand"]).to_dict()
    )


def test_help_states_units() -> None:
    doc = nereis.Scenario.__doc__ or ""
    for unit in (" m ", " kg ", "kg/s", "deg", "Hz", "rad", "m/s"):
        assert unit in doc, unit
    assert "(W)" in (nereis.SimulationResult.__doc__ or "")
    assert "(s)" in (nereis.Trajectory.__doc__ or "")


BAD_FILES = [
    # (file text, a part of the message)
    (TOML_REQUIRED + '[robot]\nlinks = "many"\n', "invalid type"),
    ("[gait\n", "bad.toml:1:"),
    ('[gait]\namplitude_deg = 30.0\n', "substrate"),
    (TOML_REQUIRED + "[robot]\nlenght_m = 0.1\n", "lenght_m"),
    (TOML_REQUIRED + "[robot]\nlinks = 1\n", "robot.links"),
    ('[substrate]\npreset = "fine-sand-single-blade-transverse"\n[gait]\namplitude_deg = -5.0\n', "gait.amplitude_deg"),
    ('[substrate]\npreset = "mud"\n[gait]\namplitude_deg = 30.0\n', "mud"),
    ('[substrate]\ntangential = { law = "viscous", c = -1.0 }\nnormal = { law = "viscous", c = 0.2 }\n[gait]\namplitude_deg = 30.0\n', "substrate"),
    (TOML_REQUIRED + "[simulation]\nmax_cycles = 0\n", "simulation.max_cycles"),
    (TOML_REQUIRED + '[simulation]\nmodel = "quasi-static"\n', "quasi-static"),
]


@pytest.mark.parametrize("text, part", BAD_FILES)
def test_bad_files_raise_the_cli_message(tmp_path: Path, text: str, part: str) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(text)
    expected = cli_error(f)
    with pytest.raises(ValueError) as e:
        nereis.Scenario.from_file(f)
    got = str(e.value)
    assert part in got
    if ":1:" in expected.split(" ")[0] or got.split(" ")[0].count(":") > 1:
        # TOML syntax and type errors: the same `FILE:LINE:COL: message`; the command adds the
        # dotted key in parentheses.
        assert expected.startswith(got), (expected, got)
    else:
        assert got == expected


def test_missing_file_is_an_os_error(tmp_path: Path) -> None:
    with pytest.raises(OSError, match="missing.toml"):
        nereis.Scenario.from_file(tmp_path / "missing.toml")
    with pytest.raises(OSError, match="directory"):
        nereis.Scenario.from_file(tmp_path)


BAD_DICTS: list[tuple[dict[str, Any], str]] = [
    ({"robot": {"lenght_m": 0.1}}, "lenght_m"),
    ({"gait": {"amplitude_deg": 30.0, "frequency": 1.0}}, "frequency"),
    ({"gait": {"amplitude_deg": "thirty"}}, "key gait.amplitude_deg"),
    ({"robot": {"links": 1}}, "robot.links"),
    ({"gait": {"amplitude_deg": -5.0}}, "gait.amplitude_deg"),
    ({"substrate": {"preset": "mud"}}, "mud"),
    ({"substrate": viscous(-1.0, 0.2)}, "substrate"),
    ({"simulation": {"max_cycles": 0}}, "simulation.max_cycles"),
    ({"substrate": {"preset": "fine-sand-single-blade-transverse"}, "simulation": {"model": "quasi-static"}}, "quasi-static"),
    ({"gait": {"kind": "slither"}}, "slither"),
    ({"robot": {"links": 5}, "substrate": None}, "substrate"),
]


@pytest.mark.parametrize("bad, part", BAD_DICTS)
def test_bad_dicts_raise_value_error_naming_the_key(bad: dict[str, Any], part: str) -> None:
    with pytest.raises(ValueError) as e:
        nereis.Scenario.from_dict(with_required(bad))
    assert part in str(e.value)
    assert str(e.value).startswith("scenario: ")


def test_an_unsteady_run_says_so() -> None:
    s = nereis.Scenario.from_dict(with_required({"simulation": {"max_cycles": 2, "min_cycles": 1}}))
    r = s.simulate()
    assert not r.steady and r.cycles == 2 and math.isfinite(r.stride_m)


# Non-finite numbers: a dict's NaN or infinity is refused with the message the command gives for
# `nan` or `inf` in a file (they were once read as missing keys: links=nan gave the 11-link
# default, frequency_hz=nan 1 Hz).
NON_FINITE = [
    # (table, key, value)
    ("gait", "frequency_hz", math.nan),
    ("gait", "frequency_hz", math.inf),
    ("gait", "amplitude_deg", -math.inf),
    ("gait", "offset_deg", math.nan),
    ("robot", "length_m", math.nan),
    ("robot", "mass_kg", -math.inf),
    ("simulation", "cycle_rtol", math.nan),
    ("simulation", "gravity_m_per_s2", math.inf),
]


def toml_value(v: Any) -> str:
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return repr(v)


def toml_of(d: dict[str, dict[str, Any]]) -> str:
    """A scenario dict of tables as a TOML file (TOML spells NaN and infinity nan, inf)."""
    return "".join(
        f"[{table}]\n" + "".join(f"{k} = {toml_value(v)}\n" for k, v in body.items())
        for table, body in d.items()
    )


@pytest.mark.parametrize("table, key, value", NON_FINITE)
def test_non_finite_numbers_are_refused_as_by_the_command(
    tmp_path: Path, table: str, key: str, value: float
) -> None:
    d = with_required({table: {**REQUIRED.get(table, {}), key: value}})
    f = tmp_path / "bad.toml"
    f.write_text(toml_of(d))
    expected = cli_error(f)
    assert expected.startswith(f"{f}: ")
    with pytest.raises(ValueError) as e:
        nereis.Scenario.from_dict(d)
    assert str(e.value) == "scenario: " + expected[len(f"{f}: "):]


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_in_integer_and_list_keys(value: float) -> None:
    with pytest.raises(ValueError, match="robot.links"):
        nereis.Scenario.from_dict(with_required({"robot": {"links": value}}))
    with pytest.raises(ValueError, match=r"start.pose\[2\]"):
        nereis.Scenario.from_dict(with_required({"start": {"pose": [0.0, 0.0, value]}}))
    with pytest.raises(ValueError, match="substrate.tangential.c"):
        nereis.Scenario.from_dict({**REQUIRED, "substrate": viscous(value, 0.2)})


def test_ctrl_c_stops_a_single_run(sigint_raises: None) -> None:
    # 100,000 cycles of the 11-link robot on Coulomb friction (minutes); the run checks for
    # signals between its steps, so the interrupt raises at once instead of at the end.
    s = nereis.Scenario.from_dict(
        {"substrate": coulomb(0.3, 0.15), "gait": {"amplitude_deg": 30.0},
         "simulation": {"min_cycles": 100_000, "max_cycles": 100_000}}
    )
    assert interrupted(s.simulate, 0.3) < 3.0
    # Still usable afterwards.
    short = nereis.Scenario.from_dict(with_required({"simulation": {"min_cycles": 1, "max_cycles": 2}}))
    assert short.simulate().cycles == 2


def test_an_error_controlled_trajectory_has_a_row_per_step_and_a_bound() -> None:
    # Issue 30 (1): the replay sampled every cycle at the first (microsecond) error-control
    # step: a million rows a cycle. Now the start and every step of the run, and max_rows
    # refuses a longer one before recording it.
    s = nereis.Scenario.from_dict(
        {
            "robot": {"links": 5},
            "substrate": viscous(0.44, 0.22),
            "gait": {"amplitude_deg": 30.0},
            "simulation": {"model": "dynamic", "tolerance": 1e-5, "max_cycles": 2, "min_cycles": 1},
        }
    )
    r = s.simulate(trajectory=True)
    assert r.trajectory is not None
    steps = r.accuracy["steps_accepted"]
    assert len(r.trajectory.time_s) == steps + 1 < 5000
    assert r.trajectory.time_s[-1] == pytest.approx(r.cycles * r.period_s, rel=1e-12)
    with pytest.raises(ValueError, match=rf"{steps + 1} rows.*max_rows"):
        s.simulate(trajectory=True, max_rows=steps)


def test_an_unknown_preset_lists_every_valid_name() -> None:
    # Issue 30 (5): the list was cut ("fine-sand-single-bl... (185 bytes)").
    with pytest.raises(ValueError) as e:
        nereis.Scenario.from_dict({"substrate": {"preset": "sand"}, "gait": {"amplitude_deg": 30.0}})
    for name in nereis.presets():
        assert name in str(e.value)
