"""Shared helpers: the repository root, the `nereis` command, scenario files and dicts.

`nereis.Scenario.from_file` reads the same schema as the command (`[robot]`, `[substrate]`,
`[gait]`, `[start]`, `[simulation]`), so the tests give both the same files.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[3]
HERE = Path(__file__).resolve().parent

# Scenario files read by both the command and the bindings.
FILES = {
    "fine-sand": ROOT / "scenarios" / "forward-fine-sand.toml",
    "viscous-ratio2": ROOT / "crates" / "nereis-cli" / "tests" / "scenarios" / "viscous-ratio2.toml",
    "coulomb-turning": HERE / "scenarios" / "coulomb-turning.toml",
}


def viscous(c_t: float, c_n: float) -> dict[str, Any]:
    """A `substrate` table: viscous law (3) with c_T, c_N in kg/s."""
    return {"tangential": {"law": "viscous", "c": c_t}, "normal": {"law": "viscous", "c": c_n}}


def coulomb(mu_t: float, mu_n: float) -> dict[str, Any]:
    """A `substrate` table: Coulomb box law (4)."""
    return {"tangential": {"law": "coulomb", "mu": mu_t}, "normal": {"law": "coulomb", "mu": mu_n}}


def nereis_binary() -> Path:
    """The `nereis` command: $NEREIS_BIN, else target/release/nereis, else target/debug/nereis."""
    env = os.environ.get("NEREIS_BIN")
    candidates = [Path(env)] if env else []
    candidates += [ROOT / "target" / "release" / "nereis", ROOT / "target" / "debug" / "nereis"]
    for c in candidates:
        if c.is_file():
            return c
    pytest.fail(
        "the nereis command is not built: run `cargo build -p nereis-cli` (or set NEREIS_BIN)"
    )


def run_cli(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(nereis_binary()), *args], capture_output=True, text=True, check=check
    )


def cli_json(path: Path) -> dict[str, Any]:
    out = run_cli("simulate", str(path), "--json").stdout
    value: dict[str, Any] = json.loads(out)
    return value


def cli_error(path: Path) -> str:
    """The message `nereis simulate` prints for a bad file (after `nereis: error: `)."""
    p = run_cli("simulate", str(path), "--json", check=False)
    assert p.returncode != 0, p.stdout
    line = p.stderr.strip().splitlines()[-1]
    prefix = "nereis: error: "
    assert line.startswith(prefix), line
    return line[len(prefix):]


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT


@pytest.fixture
def sigint_raises() -> Iterator[None]:
    """SIGINT handled by Python (KeyboardInterrupt) for the test.

    A process started in the background by a non-interactive shell (`.ci/run &`, a job runner)
    inherits SIGINT *ignored*; Python then leaves it ignored, and `_thread.interrupt_main()` and
    Ctrl-C do nothing, so a test that interrupts the main thread would see no exception however
    the bindings behave (the cause of a CI failure once taken for a race). The test installs
    Python's handler, as an interactive session has it, and restores what was there.
    """
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


@contextlib.contextmanager
def interrupt_after(seconds: float) -> Iterator[threading.Event]:
    """Sends SIGINT to this process (as Ctrl-C does) from a timer thread after `seconds`; the
    event says whether it was sent. The timer is stopped and joined on exit, so no signal
    arrives after the block."""
    sent = threading.Event()

    def send() -> None:
        sent.set()
        os.kill(os.getpid(), signal.SIGINT)

    timer = threading.Timer(seconds, send)
    try:
        timer.start()
        yield sent
    finally:
        timer.cancel()
        if timer.ident is not None:
            timer.join()


def interrupted(call: Callable[[], object], after_s: float) -> float:
    """Runs `call` with a SIGINT sent after `after_s` seconds and returns how long it took to
    raise KeyboardInterrupt; fails, saying which, if the call returned normally. (A signal that
    lands before the call starts, in the timer's start-up, is tried again, at most 3 times.)
    Needs the `sigint_raises` fixture."""
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    for _ in range(3):
        phase = "starting"
        start = time.perf_counter()
        try:
            with interrupt_after(after_s) as sent:
                phase = "called"
                call()
                phase = "returned"
                # A call that returned before the signal: let it arrive here, inside the block.
                sent.wait(after_s + 5.0)
                time.sleep(0.05)
        except KeyboardInterrupt:
            pass
        elapsed = time.perf_counter() - start
        if phase != "starting":
            break
    assert phase != "starting", "the SIGINT landed before the call three times"
    assert sent.is_set(), "the SIGINT was never sent"
    assert phase == "called", f"SIGINT sent after {after_s} s; the call returned normally after {elapsed:.2f} s"
    return elapsed
