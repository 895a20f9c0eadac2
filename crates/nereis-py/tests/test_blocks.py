"""The building blocks: friction laws, gaits, the step-by-step simulation, the servo encoder.
Each is checked against the closed forms of the paper (MODEL.md sections 3-4) or the protocol
spec's byte layouts, computed here in numpy."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

import nereis
from conftest import coulomb, interrupted, viscous

G = 9.81


# -- friction -----------------------------------------------------------------------------

def test_viscous_law_is_minus_c_v() -> None:
    law = nereis.FrictionLaw.viscous(0.44, 0.22)
    v_t = np.linspace(-0.05, 0.05, 101)
    v_n = np.linspace(0.03, -0.02, 101)
    f_t, f_n = law.forces(v_t, v_n)
    assert f_t.shape == (101,) and f_t.dtype == np.float64
    assert np.allclose(f_t, -0.44 * v_t, rtol=1e-15, atol=0)
    assert np.allclose(f_n, -0.22 * v_n, rtol=1e-15, atol=0)


def test_coulomb_box_saturates_beyond_the_ramp() -> None:
    m, eps = 0.05, 1e-5
    law = nereis.FrictionLaw.coulomb_box(0.3, 0.15, mass_kg=m, regularization_m_per_s=eps)
    assert law.weight_n == pytest.approx(m * G, rel=1e-15)
    v = np.array([[-1e-2, -2e-5, -5e-6, 0.0], [5e-6, 2e-5, 1e-2, 3.0]])
    f_t, f_n = law.forces(v, -v)
    assert f_t.shape == (2, 4)
    ramp = np.clip(v / eps, -1, 1)
    assert np.allclose(f_t, -0.3 * m * G * ramp, rtol=1e-14, atol=1e-18)
    assert np.allclose(f_n, 0.15 * m * G * ramp, rtol=1e-14, atol=1e-18)


def test_fine_sand_is_the_general_law_of_table_i() -> None:
    # Single blade, transverse (Table I): tangential mu = 0.88, sigma = 1.18; normal mu = 0.73,
    # sigma = 1.08; v_b = 1 mm/s; law (5) F = -sgn(v) m g (mu + (sigma - mu) exp(-|3v/2v_b|^3)).
    law = nereis.FrictionLaw.preset("fine-sand-single-blade-transverse")
    v = np.geomspace(1e-4, 5e-2, 200)
    f_t, f_n = law.forces(v, -v)
    w = 0.033 * G

    def general(mu: float, sigma: float, v: np.ndarray) -> np.ndarray:
        return -np.sign(v) * w * (mu + (sigma - mu) * np.exp(-np.abs(1.5 * v / 1e-3) ** 3))

    assert np.allclose(f_t, general(0.88, 1.18, v), rtol=1e-13)
    assert np.allclose(f_n, general(0.73, 1.08, -v), rtol=1e-13)
    assert "fine-sand-single-blade-transverse" in nereis.presets()
    # The same law written out as a scenario's substrate table.
    table = nereis.FrictionLaw.from_dict({
        "tangential": {"law": "general", "mu": 0.88, "sigma": 1.18, "v_b": 1e-3},
        "normal": {"law": "general", "mu": 0.73, "sigma": 1.08, "v_b": 1e-3},
    })
    g_t, g_n = table.forces(v, -v)
    assert np.allclose(g_t, general(0.88, 1.18, v), rtol=1e-13)
    assert np.allclose(g_n, general(0.73, 1.08, -v), rtol=1e-13)


def test_strided_and_contiguous_inputs_agree() -> None:
    law = nereis.FrictionLaw.preset("fine-sand-single-blade-transverse")
    v = np.linspace(-0.02, 0.02, 40).reshape(8, 5)
    f_t, f_n = law.forces(v[::2, ::-1], v.T[::-1, ::2].T)  # two non-contiguous layouts
    g_t, g_n = law.forces(np.ascontiguousarray(v[::2, ::-1]), np.ascontiguousarray(v[::2, ::-1]))
    assert f_t.shape == (4, 5)
    assert np.array_equal(f_t, g_t) and np.array_equal(f_n, g_n)


def test_friction_errors() -> None:
    law = nereis.FrictionLaw.viscous(0.1, 0.1)
    with pytest.raises(ValueError, match="same shape"):
        law.forces(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError):
        nereis.FrictionLaw.viscous(-1.0, 0.1)
    with pytest.raises(ValueError, match="mud"):
        nereis.FrictionLaw.preset("mud")
    with pytest.raises(ValueError, match="substrate"):
        nereis.FrictionLaw.from_dict({"tangential": {"law": "viscous"}})


# -- gaits --------------------------------------------------------------------------------

def test_forward_gait_is_equation_6() -> None:
    n, a, f = 11, 30.0, 0.8
    gait = nereis.Gait(n, amplitude_deg=a, frequency_hz=f)
    assert gait.joint_count == 10 and gait.period_s == pytest.approx(1 / f)
    t = np.linspace(0.0, 2.0, 57)
    phi, dphi, ddphi = gait.evaluate(t)
    assert phi.shape == (57, 10) and phi.dtype == np.float64
    lag = 2 * math.pi / n
    i = np.arange(1, n)  # joint i in column i - 1
    theta = 2 * math.pi * f * t[:, None] + (n - i)[None, :] * lag
    amp = math.radians(a)
    assert np.allclose(phi, amp * np.sin(theta), atol=1e-14)
    assert np.allclose(dphi, 2 * math.pi * f * amp * np.cos(theta), atol=1e-13)
    assert np.allclose(ddphi, -((2 * math.pi * f) ** 2) * amp * np.sin(theta), atol=1e-12)
    assert np.array_equal(gait.angles(t), phi)


def test_turning_gait_adds_the_offset() -> None:
    gait = nereis.Gait(7, kind="turning", amplitude_deg=20.0, offset_deg=5.0, phase_lag_rad=0.5)
    t = np.array([0.1, 0.37])
    i = np.arange(1, 7)
    theta = 2 * math.pi * t[:, None] + (7 - i)[None, :] * 0.5
    expected = math.radians(20) * np.sin(theta) + math.radians(5)
    assert np.allclose(gait.angles(t), expected, atol=1e-14)


def test_gait_errors() -> None:
    with pytest.raises(ValueError, match="amplitude_deg"):
        nereis.Gait(11)
    with pytest.raises(ValueError, match="offset"):
        nereis.Gait(11, amplitude_deg=30.0, offset_deg=3.0)  # forward needs psi = 0
    with pytest.raises(ValueError, match="colour"):
        nereis.Gait(11, amplitude_deg=30.0, colour="red")


# -- step-by-step simulation --------------------------------------------------------------

QS = {
    "robot": {"links": 5},
    "substrate": viscous(0.44, 0.22),
    "gait": {"amplitude_deg": 30.0},
    "simulation": {"model": "quasi-static"},
}
DYN = dict(QS, simulation={"model": "dynamic"}, start={"heading": "central-link"})


def test_without_commands_it_follows_the_scenario_run() -> None:
    s = nereis.Scenario.from_dict(DYN)
    r = s.simulate(trajectory=True)
    assert r.trajectory is not None
    sim = nereis.Simulation(s)
    for _ in range(3):
        sim.advance(1.0)  # whole cycles: the same steps as the metrics' grid
    assert sim.time_s == pytest.approx(3.0, rel=1e-12)
    per_cycle = (len(r.trajectory.time_s) - 1) // r.cycles
    k = 3 * per_cycle
    assert sim.pose() == pytest.approx(r.trajectory.pose[k], abs=1e-9)
    assert sim.link_centres() == pytest.approx(r.trajectory.link_centres_m[k], abs=1e-9)
    assert sim.joint_angles().shape == (4,) and sim.link_forces().shape == (5, 2)


SAND = {"substrate": {"preset": "fine-sand-single-blade-transverse"}, "gait": {"amplitude_deg": 30.0}}


def first_cycle_mean_axis(r: Any) -> float:
    """The angle (rad) of the first cycle's mean body axis of a recorded run: the cycle mean
    (trapezoidal, over the recorded steps) of the centre of link N - 1 minus that of link 0."""
    per_cycle = (len(r.trajectory.time_s) - 1) // r.cycles
    c = r.trajectory.link_centres_m[: per_cycle + 1]
    e = c[:, -1] - c[:, 0]
    m = 0.5 * (e[:-1] + e[1:]).mean(axis=0)
    return math.atan2(m[1], m[0])


@pytest.mark.parametrize("scenario", [SAND, QS], ids=["fine-sand-11", "viscous-5-quasi-static"])
def test_simulation_starts_where_the_scenario_run_starts(scenario: dict[str, Any]) -> None:
    # The default start (start.heading = "mean-axis"): Simulation(s) starts at the pose and the
    # link centres of s.simulate()'s run (it put the central link along +x before).
    s = nereis.Scenario.from_dict(scenario)
    r = s.simulate(trajectory=True)
    assert r.trajectory is not None
    sim = nereis.Simulation(s)
    assert sim.pose() == pytest.approx(r.trajectory.pose[0], abs=1e-12)
    assert sim.link_centres() == pytest.approx(r.trajectory.link_centres_m[0], abs=1e-12)


def test_the_trajectory_starts_as_its_docstring_says() -> None:
    # Trajectory's docstring: the first cycle's mean body axis along +x, so pose[0, 2] is not 0
    # (-0.555 rad for the 11-link forward gait, A 30 deg, on fine sand).
    r = nereis.Scenario.from_dict(SAND).simulate(trajectory=True)
    assert r.trajectory is not None
    assert abs(first_cycle_mean_axis(r)) < 1e-9
    assert r.trajectory.pose[0, 2] == pytest.approx(-0.555, abs=5e-4)
    assert "pose[0, 2]" in (nereis.Trajectory.__doc__ or "")
    # With start.heading = "central-link" the central link starts along start.pose's angle.
    central = nereis.Scenario.from_dict(dict(SAND, start={"heading": "central-link", "pose": [0.0, 0.0, 0.3]}))
    assert nereis.Simulation(central).pose() == pytest.approx([0.0, 0.0, 0.3], abs=1e-15)


def test_quasi_static_viscous_stride_is_rate_independent() -> None:
    # Without inertia a viscous body moves the same distance per cycle at any frequency, so
    # doubling f doubles the distance per second.
    sim = nereis.Simulation(nereis.Scenario.from_dict(QS))
    sim.advance(2.0)
    c0 = sim.centre_of_mass()
    sim.advance(1.0)
    one_cycle = np.linalg.norm(sim.centre_of_mass() - c0)
    sim.set_frequency(2.0)
    sim.advance(1.0)  # the blend (a quarter second) and some cycles at 2 Hz
    assert sim.gait()["frequency_hz"] == 2.0
    c1 = sim.centre_of_mass()
    sim.advance(1.0)  # two whole cycles at 2 Hz
    assert np.linalg.norm(sim.centre_of_mass() - c1) == pytest.approx(2 * one_cycle, rel=1e-3)


def test_zero_amplitude_stops_the_robot() -> None:
    sim = nereis.Simulation(nereis.Scenario.from_dict(DYN))
    sim.advance(2.0)
    sim.blend_s = 0.5
    sim.set_amplitude(0.0)
    sim.advance(3.0)
    assert np.abs(sim.joint_angles()).max() < 1e-12
    c = sim.centre_of_mass()
    sim.advance(1.0)
    # Straight, still body on viscous ground: the motion has decayed.
    assert np.linalg.norm(sim.centre_of_mass() - c) < 1e-9
    assert sim.power_w() < 1e-12


def scenario_message(gait: dict[str, Any]) -> str:
    """The message of a scenario whose `[gait]` is `gait` (the scenario file's checks)."""
    with pytest.raises(ValueError) as e:
        nereis.Scenario.from_dict(dict(QS, gait=gait))
    text = str(e.value)
    assert text.startswith("scenario: ")
    return text[len("scenario: "):]


SETTERS = [
    # (setter, value, the scenario's gait table with that value)
    ("set_amplitude", 1e300, {"amplitude_deg": 1e300}),
    ("set_amplitude", -1.0, {"amplitude_deg": -1.0}),
    ("set_amplitude", math.nan, {"amplitude_deg": math.nan}),
    ("set_frequency", 0.0, {"amplitude_deg": 30.0, "frequency_hz": 0.0}),
    ("set_frequency", math.inf, {"amplitude_deg": 30.0, "frequency_hz": math.inf}),
    ("set_frequency", 1e3, {"amplitude_deg": 30.0, "frequency_hz": 1e3}),
    ("set_phase_lag", 100.0, {"amplitude_deg": 30.0, "phase_lag_rad": 100.0}),
    ("set_phase_lag", math.nan, {"amplitude_deg": 30.0, "phase_lag_rad": math.nan}),
    ("set_offset", 1e300, {"amplitude_deg": 30.0, "kind": "turning", "offset_deg": 1e300}),
]


@pytest.mark.parametrize("setter, value, gait", SETTERS)
def test_setters_check_as_the_scenario_file(setter: str, value: float, gait: dict[str, Any]) -> None:
    sim = nereis.Simulation(nereis.Scenario.from_dict(QS))
    before = sim.gait()
    with pytest.raises(ValueError) as e:
        getattr(sim, setter)(value)
    assert str(e.value) == "gait command: " + scenario_message(gait)
    # Nothing was kept: the run goes on with the old gait and finite power.
    sim.advance(0.5)
    assert sim.gait() == before
    assert math.isfinite(sim.power_w())


def test_setters_accept_the_scenario_files_range_in_any_order() -> None:
    sim = nereis.Simulation(nereis.Scenario.from_dict(QS))
    sim.set_offset(10.0)  # forward + offset: only the combination is refused, when applied
    sim.set_kind("turning")
    sim.set_amplitude(180.0)
    sim.set_frequency(100.0)
    sim.advance(0.01)
    g = sim.gait()
    assert g["kind"] == "turning" and g["amplitude_deg"] == pytest.approx(180.0)
    assert g["offset_deg"] == pytest.approx(10.0) and g["frequency_hz"] == 100.0
    with pytest.raises(ValueError, match="paper's gaits"):
        sim.set_kind("table")
    even = nereis.Simulation(nereis.Scenario.from_dict(dict(QS, robot={"links": 4})))
    with pytest.raises(ValueError, match="robot.links"):
        even.set_kind("rotation")


def test_advance_stops_on_ctrl_c(sigint_raises: None) -> None:
    # 20,000 s of the 11-link robot on Coulomb friction take about half a minute; the
    # interrupt stops it between two steps, and the simulation stays where it got to.
    sim = nereis.Simulation(
        nereis.Scenario.from_dict({"substrate": coulomb(0.3, 0.15), "gait": {"amplitude_deg": 30.0}})
    )
    assert interrupted(lambda: sim.advance(20_000.0), 0.3) < 3.0
    t = sim.time_s
    assert 0.0 < t < 20_000.0
    sim.advance(0.5)
    assert sim.time_s == pytest.approx(t + 0.5, rel=1e-12)


def test_simulation_errors() -> None:
    sim = nereis.Simulation(nereis.Scenario.from_dict(QS))
    with pytest.raises(ValueError, match="kind"):
        sim.set_kind("slither")
    sim.set_offset(5.0)  # forward gait with an offset: refused when applied
    with pytest.raises(ValueError, match="offset"):
        sim.advance(0.1)
    with pytest.raises(ValueError, match="duration_s"):
        sim.advance(-1.0)


# -- servo encoder ------------------------------------------------------------------------

def quarter_us(angle: np.ndarray, neutral: float = 1500.0, per_rad: float = 2000 / math.pi) -> np.ndarray:
    return np.rint(4 * (neutral + per_rad * angle)).astype(int)


def test_maestro_compact_bytes() -> None:
    # Set Multiple Targets (spec section 4): 0x9F, count, first channel, then each target in
    # quarter-us as 7 low bits, 7 high bits.
    angles = np.array([0.0, 0.1, -0.2])
    enc = nereis.ServoEncoder(3, first_channel=3)
    got = enc.encode(angles)
    q = quarter_us(angles)
    expected = bytes([0x9F, 3, 3] + [b for t in q for b in (t & 0x7F, t >> 7)])
    assert got == expected and enc.frame_len == len(expected)
    assert nereis.ServoEncoder(2, first_channel=3).encode(np.zeros(2)) == bytes(
        [0x9F, 0x02, 0x03, 0x70, 0x2E, 0x70, 0x2E]
    )


def test_ssc_and_pololu_bytes_and_many_frames() -> None:
    # Old controller, absolute position: 80 01 04 servo, half-us high 7 bits first.
    assert nereis.ServoEncoder(1, "ssc").encode(np.zeros(1)) == bytes([0x80, 0x01, 0x04, 0x00, 0x17, 0x38])
    enc = nereis.ServoEncoder(2, "maestro-pololu", device=12)
    frames = np.array([[0.0, 0.0], [0.05, -0.05]])
    out = enc.encode(frames)
    assert len(out) == 2 * enc.frame_len
    q = quarter_us(frames[1])
    assert out[enc.frame_len:] == bytes([0xAA, 12, 0x1F, 2, 0] + [b for t in q for b in (t & 0x7F, t >> 7)])


def test_servo_limits_and_errors() -> None:
    enc = nereis.ServoEncoder(1)
    with pytest.raises(ValueError, match="outside"):
        enc.encode(np.array([1.0]))  # 1500 + 637 us > 2000 us
    sat = nereis.ServoEncoder(1, limit="saturate")
    assert sat.encode(np.array([1.0])) == bytes([0x9F, 1, 0, 8000 & 0x7F, 8000 >> 7])
    with pytest.raises(ValueError, match="protocol"):
        nereis.ServoEncoder(3, "rs485")
    with pytest.raises(ValueError, match="shape"):
        enc.encode(np.zeros(3))
