"""The Fig. 6 example runs, writes a PNG and shows the paper's viscous claims on a coarse grid."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "fig6.py"


def load_example():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("fig6", EXAMPLE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["fig6"] = module
    spec.loader.exec_module(module)
    return module


def test_fig6_writes_a_png_with_the_papers_signs(tmp_path: Path) -> None:
    fig6 = load_example()
    data = fig6.study(per_side=1, amplitudes=3)  # ratios 1/4, 1, 4 x A = 10, 30, 50 deg
    s, p = data["stride_m"], data["power_w"]
    # MODEL.md section 6 item 1: S_L < 0 below ratio 1 (eel-like), 0 at 1, > 0 above; P is
    # least at ratio 1 and grows with A.
    assert (s[0] < 0).all() and (s[2] > 0).all() and np.abs(s[1]).max() < 1e-9
    assert (p[1] < p[0]).all() and (p[1] < p[2]).all()
    assert (np.diff(p, axis=1) > 0).all()
    out = tmp_path / "fig6.png"
    fig6.plot(data, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
