"""Shared fixtures: the repository root, the `nereis` command, and the scenario twins.

The CLI reads the file schema of `crates/nereis-cli` (`[substrate]`, `[simulation]`, ...);
`nereis.Scenario.from_file` reads the library's serde schema (`[law]`, `[steady]`, ...). Until
both read one schema, each test scenario here has a library-schema twin under
`tests/scenarios/` that describes the same run.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[3]
HERE = Path(__file__).resolve().parent
TWINS = HERE / "scenarios"

# (CLI scenario file, its library-schema twin)
PAIRS = {
    "fine-sand": (ROOT / "scenarios" / "forward-fine-sand.toml", TWINS / "forward-fine-sand.toml"),
    "viscous-ratio2": (
        ROOT / "crates" / "nereis-cli" / "tests" / "scenarios" / "viscous-ratio2.toml",
        TWINS / "viscous-ratio2.toml",
    ),
    "coulomb-turning": (TWINS / "cli-coulomb-turning.toml", TWINS / "coulomb-turning.toml"),
}


def nereis_binary() -> Path:
    """The `nereis` command: $NEREIS_BIN, else target/release/nereis, else target/debug/nereis."""
    env = os.environ.get("NEREIS_BIN")
    candidates = [Path(env)] if env else []
    candidates += [ROOT / "target" / "release" / "nereis", ROOT / "target" / "debug" / "nereis"]
    for c in candidates:
        if c.is_file():
            return c
    pytest.fail(
        "the nereis command is not built: run `cargo build --release -p nereis-cli` "
        "(or set NEREIS_BIN)"
    )


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(nereis_binary()), *args], capture_output=True, text=True, check=True
    )


def cli_json(path: Path) -> dict[str, Any]:
    out = run_cli("simulate", str(path), "--json").stdout
    value: dict[str, Any] = json.loads(out)
    return value


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT
