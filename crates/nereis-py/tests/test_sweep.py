"""nereis.sweep: columns, equality with single runs and with `nereis sweep`, GIL, Ctrl-C."""

from __future__ import annotations

import csv
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import nereis
from conftest import FILES, coulomb, interrupted, run_cli, viscous

BASE = {
    "robot": {"links": 5},
    "substrate": viscous(0.22, 0.22),
    "gait": {"amplitude_deg": 30.0},
    "simulation": {"model": "quasi-static"},
}

HEADER_TAIL = [
    "links", "law", "ratio", "gait", "amplitude_deg", "frequency_hz", "phase_lag_rad",
    "offset_deg", "model", "steady", "cycles", "stride_m", "stride_body_lengths",
    "velocity_m_per_s", "velocity_m_per_h", "power_w", "efficiency", "head_force_n",
    "heading_change_deg", "lateral_m", "error",
]


def test_columns_names_dtypes_and_row_major_order() -> None:
    s = nereis.Scenario.from_dict(BASE)
    ratios = np.array([0.5, 1.0, 2.0])
    amps = np.linspace(10.0, 40.0, 4)
    r = nereis.sweep(s, {"law.ratio": ratios, "gait.amplitude_deg": amps})
    assert list(r) == ["index", "law.ratio", "gait.amplitude_deg", *HEADER_TAIL]
    for name in r:
        assert r[name].shape == (12,), name
    assert r["index"].dtype == np.int64 and list(r["index"]) == list(range(12))
    assert r["steady"].dtype == np.bool_ and r["steady"].all()
    assert r["cycles"].dtype == np.int64 and r["links"].dtype == np.int64
    for name in ["law.ratio", "stride_m", "power_w", "ratio", "amplitude_deg"]:
        assert r[name].dtype == np.float64
    assert r["law"].dtype == object and set(r["law"]) == {"viscous"}
    assert list(r["error"]) == [None] * 12
    # Row-major: the last axis fastest.
    assert np.array_equal(r["law.ratio"], np.repeat(ratios, 4))
    assert np.array_equal(r["gait.amplitude_deg"], np.tile(amps, 3))
    assert np.array_equal(r["amplitude_deg"], r["gait.amplitude_deg"])
    # law.ratio keeps the smaller coefficient at 0.22 kg/s (the paper's study).
    assert np.allclose(r["ratio"], r["law.ratio"], rtol=1e-12)
    # Polychaete-like above ratio 1, eel-like below, none at 1 (MODEL.md section 6 item 1).
    stride = r["stride_m"].reshape(3, 4)
    assert (stride[0] < 0).all() and (stride[2] > 0).all()
    assert np.abs(stride[1]).max() < 1e-9


def test_each_point_equals_a_single_run() -> None:
    s = nereis.Scenario.from_dict(BASE)
    r = nereis.sweep(s, {"law.ratio": np.array([0.5, 2.0]), "gait.frequency_hz": [0.5, 1.5]})
    for i in range(4):
        c_t, c_n = (0.22, 0.44) if r["law.ratio"][i] < 1 else (0.44, 0.22)
        d = dict(BASE, substrate=viscous(c_t, c_n))
        d["gait"] = {"amplitude_deg": 30.0, "frequency_hz": float(r["gait.frequency_hz"][i])}
        one = nereis.Scenario.from_dict(d).simulate()
        assert r["stride_m"][i] == one.stride_m
        assert r["power_w"][i] == one.power_w
        assert r["cycles"][i] == one.cycles


def test_equals_the_cli_sweep_csv(tmp_path: Path) -> None:
    path = FILES["viscous-ratio2"]
    out = tmp_path / "sweep.csv"
    run_cli(
        "sweep", str(path), "--vary", "gait.amplitude_deg=10:50:3",
        "--vary", "gait.frequency_hz=0.5,1.5", "--out", str(out), "--threads", "1",
    )
    with out.open() as f:
        rows = list(csv.DictReader(f))
    r = nereis.sweep(
        nereis.Scenario.from_file(path),
        {"gait.amplitude_deg": np.linspace(10, 50, 3), "gait.frequency_hz": [0.5, 1.5]},
    )
    # The file's last column is the sweep's fingerprint (the same in every row); the rest are
    # the columns of `nereis.sweep`.
    assert list(rows[0]) == list(r) + ["fingerprint"]
    assert len({row.pop("fingerprint") for row in rows}) == 1
    assert len(rows) == len(r["index"]) == 6
    for i, row in enumerate(rows):
        for name, cell in row.items():
            value = r[name][i]
            if isinstance(value, (str, type(None))):
                assert (value or "") == cell, name
            elif isinstance(value, np.bool_):
                assert str(bool(value)).lower() == cell, name
            elif cell == "":
                assert np.isnan(value), name
            else:
                assert float(cell) == value, name


def test_name_axes_and_failed_points() -> None:
    s = nereis.Scenario.from_dict(BASE)
    r = nereis.sweep(s, {"simulation.model": ["quasi-static", "dynamic"], "robot.links": [4.0, 5.0]})
    assert list(r["model"]) == ["quasi-static", "quasi-static", "dynamic", "dynamic"]
    assert r["simulation.model"].dtype == object and list(r["links"]) == [4, 5, 4, 5]
    # Four links and the rotation gait (odd links only) fail as rows, not exceptions, past
    # the first point (which is checked up front).
    r = nereis.sweep(s, {"gait.kind": ["rotation"], "robot.links": [5.0, 4.0]})
    assert r["error"][1] is not None and r["error"][0] is None
    assert np.isnan(r["stride_m"][1]) and np.isfinite(r["stride_m"][0])
    with pytest.raises(ValueError, match="at the first point"):
        nereis.sweep(s, {"gait.kind": ["rotation"], "robot.links": [4.0, 5.0]})


def test_axis_values_of_any_numeric_kind() -> None:
    s = nereis.Scenario.from_dict(BASE)
    ints = nereis.sweep(s, {"robot.links": np.arange(5, 9, 2)})
    listed = nereis.sweep(s, {"robot.links": [5, 7]})
    floats = nereis.sweep(s, {"robot.links": np.array([5.0, 7.0])})
    assert list(ints["links"]) == [5, 7] and ints["robot.links"].dtype == np.float64
    assert np.array_equal(ints["stride_m"], floats["stride_m"])
    assert np.array_equal(listed["stride_m"], floats["stride_m"])
    f32 = nereis.sweep(s, {"gait.amplitude_deg": np.float32([10, 20])})
    assert list(f32["amplitude_deg"]) == [10.0, 20.0]


def test_bad_axes() -> None:
    s = nereis.Scenario.from_dict(BASE)
    with pytest.raises(ValueError, match="gait.amplitude"):
        nereis.sweep(s, {"gait.amplitude": np.array([1.0])})
    with pytest.raises(ValueError, match="gait.kind"):
        nereis.sweep(s, {"gait.kind": np.array([1.0])})
    with pytest.raises(ValueError, match="law.ratio"):
        nereis.sweep(s, {"law.ratio": ["high"]})
    with pytest.raises(ValueError, match="threads"):
        nereis.sweep(s, {}, threads=0)


def test_progress_every_n_points() -> None:
    s = nereis.Scenario.from_dict(BASE)
    calls: list[tuple[int, int]] = []
    nereis.sweep(
        s, {"gait.amplitude_deg": np.linspace(10, 50, 12)}, progress=lambda d, t: calls.append((d, t)), every=4
    )
    assert calls and calls[-1] == (12, 12)
    assert all(t == 12 for _, t in calls)
    done = [d for d, _ in calls]
    assert done == sorted(done) and len(calls) <= 3 + 1


def test_progress_exception_stops_the_sweep() -> None:
    s = nereis.Scenario.from_dict(BASE)

    def boom(done: int, total: int) -> None:
        raise RuntimeError("stop here")

    with pytest.raises(RuntimeError, match="stop here"):
        nereis.sweep(s, {"gait.amplitude_deg": np.linspace(10, 50, 40)}, progress=boom)


DYNAMIC = {"substrate": coulomb(0.3, 0.15), "gait": {"amplitude_deg": 30.0}}


def test_the_gil_is_released_while_it_runs() -> None:
    s = nereis.Scenario.from_dict(DYNAMIC)
    # A sweep long enough to tell on this machine: the points double until it lasts 0.2 s (24
    # points were too few on an idle machine).
    points = 24
    while True:
        result: dict[str, object] = {}
        axes = {"gait.amplitude_deg": np.linspace(10, 50, points)}
        t = threading.Thread(target=lambda: result.update(r=nereis.sweep(s, axes, threads=1)))
        counter = 0
        t.start()
        start = time.perf_counter()
        while t.is_alive():
            counter += 1  # pure Python work on this thread, needs the GIL
        elapsed = time.perf_counter() - start
        t.join()
        assert "r" in result
        if elapsed > 0.2 or points >= 24 * 64:
            break
        points *= 2
    assert elapsed > 0.2, "the sweep was too short to tell"
    # Held GIL: the loop would run only in the interpreter's switch slots. Released: it runs
    # all along, millions of iterations per second.
    assert counter / elapsed > 1e5


@pytest.mark.parametrize("after_s", [0.02, 0.3])
def test_ctrl_c_interrupts_between_points(sigint_raises: None, after_s: float) -> None:
    # The interrupt at two moments: during the first point, later.
    # (The test once failed in CI with "DID NOT RAISE": started as a background job, the test
    # process had SIGINT ignored and `_thread.interrupt_main()` did nothing; the fixture
    # installs Python's handler and `interrupted` says whether the signal was sent.)
    s = nereis.Scenario.from_dict(DYNAMIC)
    axes = {"gait.amplitude_deg": np.linspace(10, 50, 2000)}
    # 2000 points take about a minute; the interrupt lands within a point or two.
    assert interrupted(lambda: nereis.sweep(s, axes, threads=1), after_s) < after_s + 5.0


def test_a_huge_thread_count_is_bounded_by_the_machine() -> None:
    # A million threads asked for two points: bounded by the cores and the points, it runs as
    # threads=2 does (once it tried to start a million threads and hung).
    s = nereis.Scenario.from_dict(BASE)
    axes = {"gait.amplitude_deg": np.array([10.0, 40.0])}
    start = time.perf_counter()
    r = nereis.sweep(s, axes, threads=10**6)
    assert time.perf_counter() - start < 10.0
    one = nereis.sweep(s, axes, threads=1)
    assert np.array_equal(r["stride_m"], one["stride_m"]) and list(r["error"]) == [None, None]
