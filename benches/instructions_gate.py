#!/usr/bin/env python3
"""The instruction-count gate: compares gungraun's counts with benches/baseline/instructions.json.

    instructions_gate.py compare SUMMARY.jsonl [--threshold PCT]
    instructions_gate.py refresh SUMMARY.jsonl
    instructions_gate.py self-test

SUMMARY.jsonl is the output of `cargo bench --bench instructions -- --output-format=json`
(one JSON object per benchmark). `benches/instructions.sh` runs the bench and calls this.

Policy (benches/README.md): a count more than THRESHOLD % (default 5) above its baseline fails
(exit 1), with a table of benchmark / baseline / current / change. A count more than THRESHOLD %
below is reported as an improvement, with the hint to refresh. A benchmark missing from either
side fails (exit 1): the baseline must name exactly the benchmarks that run. When the rustc
version differs from the baseline's, counts are expected to move without any change of ours:
the table is printed with a warning and the gate passes (exit 0) until the baseline is
refreshed. A differing Cargo.lock hash is reported but does not relax the gate: dependency
updates are commits of this repository and refresh the baseline in the same commit.
"""

import hashlib
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BASELINE = ROOT / "benches" / "baseline" / "instructions.json"
THRESHOLD_PCT = 5.0


def toolchain():
    return subprocess.run(["rustc", "--version"], check=True, capture_output=True,
                          text=True).stdout.strip()


def lock_hash(root=ROOT):
    return hashlib.sha256((root / "Cargo.lock").read_bytes()).hexdigest()[:16]


def bench_id(summary):
    """`function::id`, e.g. `cycle::dynamic_viscous`."""
    return f"{summary['function_name']}::{summary['id']}"


def instructions(summary):
    """The callgrind instruction count (Ir) of one gungraun benchmark summary (schema v7)."""
    for profile in summary["profiles"]:
        if profile["tool"] == "Callgrind":
            return int(profile["data"]["total"]["metrics"]["Ir"]["values"]["new"])
    raise ValueError(f"no callgrind Ir in the summary of {bench_id(summary)}")


def parse(path):
    counts = {}
    for line in Path(path).read_text().splitlines():
        line = line.strip()
        if line.startswith("{"):
            s = json.loads(line)
            counts[bench_id(s)] = instructions(s)
    if not counts:
        raise SystemExit(f"no benchmark summaries in {path}")
    return counts


def compare(baseline, current, rustc, lock, threshold=THRESHOLD_PCT):
    """Returns (exit code, report lines)."""
    lines, regressions, improvements, missing = [], [], [], []
    same_toolchain = baseline["rustc"] == rustc
    if not same_toolchain:
        lines.append(f"WARNING: toolchain differs from the baseline's: baseline "
                     f"'{baseline['rustc']}', now '{rustc}'. Counts move with rustc, so "
                     f"regressions only warn until the baseline is refreshed "
                     f"(benches/instructions.sh --refresh).")
    if baseline["cargo_lock_sha256"] != lock:
        lines.append(f"note: Cargo.lock differs from the baseline's (baseline "
                     f"{baseline['cargo_lock_sha256']}, now {lock}); dependency versions move "
                     f"counts too: if a dependency changed, refresh in the same commit.")
    base = baseline["instructions"]
    names = sorted(set(base) | set(current))
    width = max(len(n) for n in names)
    lines.append(f"{'benchmark':<{width}}  {'baseline':>14}  {'current':>14}  {'change':>8}")
    for name in names:
        b, c = base.get(name), current.get(name)
        if b is None or c is None:
            missing.append(name)
            lines.append(f"{name:<{width}}  {b if b is not None else '-':>14}  "
                         f"{c if c is not None else '-':>14}  {'missing':>8}")
            continue
        change = 100.0 * (c - b) / b
        flag = ""
        if change > threshold:
            regressions.append(name)
            flag = "  REGRESSION"
        elif change < -threshold:
            improvements.append(name)
            flag = "  improved"
        lines.append(f"{name:<{width}}  {b:>14}  {c:>14}  {change:>+7.2f}%{flag}")
    if improvements:
        lines.append(f"{len(improvements)} benchmark(s) improved by more than {threshold:g} %: "
                     f"refresh the baseline (benches/instructions.sh --refresh) and say why in "
                     f"the commit message.")
    if missing:
        lines.append(f"FAIL: {len(missing)} benchmark(s) in only one of baseline and run: "
                     f"refresh the baseline.")
        return 1, lines
    if regressions and same_toolchain:
        lines.append(f"FAIL: {len(regressions)} benchmark(s) rose more than {threshold:g} % "
                     f"in instructions: {', '.join(regressions)}. If intended, refresh the "
                     f"baseline in the same commit and give the reason.")
        return 1, lines
    if regressions:
        lines.append(f"WARNING (not failing: other toolchain): {len(regressions)} benchmark(s) "
                     f"rose more than {threshold:g} %.")
    else:
        lines.append(f"ok: no benchmark rose more than {threshold:g} % in instructions.")
    return 0, lines


def refresh(current, rustc, lock):
    BASELINE.parent.mkdir(parents=True, exist_ok=True)
    data = {
        "comment": "Written by benches/instructions.sh --refresh; see benches/README.md.",
        "rustc": rustc,
        "cargo_lock_sha256": lock,
        "threshold_pct": THRESHOLD_PCT,
        "instructions": dict(sorted(current.items())),
    }
    BASELINE.write_text(json.dumps(data, indent=2) + "\n")
    print(f"wrote {BASELINE} ({len(current)} benchmarks, {rustc}, Cargo.lock {lock})")


def self_test():
    """The gate's rules on made-up counts (independent of any run)."""
    base = {"rustc": "rustc 1.0", "cargo_lock_sha256": "aa",
            "instructions": {"a": 1000, "b": 2000}}
    cases = [
        ({"a": 1049, "b": 2000}, "rustc 1.0", 0, "ok:"),         # +4.9 %: within
        ({"a": 1051, "b": 2000}, "rustc 1.0", 1, "FAIL: 1"),     # +5.1 %: fails
        ({"a": 1100, "b": 1800}, "rustc 1.0", 1, "REGRESSION"),  # one up, one down
        ({"a": 900, "b": 2000}, "rustc 1.0", 0, "improved"),     # -10 %: reported
        ({"a": 1100, "b": 2000}, "rustc 2.0", 0, "WARNING"),     # other toolchain: warns
        ({"a": 1000}, "rustc 1.0", 1, "missing"),                # a benchmark disappeared
        ({"a": 1000, "b": 2000, "c": 5}, "rustc 1.0", 1, "missing"),
    ]
    failed = 0
    for current, rustc, want_code, want_text in cases:
        code, lines = compare(base, current, rustc, "aa")
        if code != want_code or not any(want_text in line for line in lines):
            failed += 1
            print(f"self-test case {current} {rustc}: exit {code}, expected {want_code} "
                  f"and '{want_text}' in:\n  " + "\n  ".join(lines))
    code, lines = compare(base, {"a": 1000, "b": 2000}, "rustc 1.0", "bb")
    if code != 0 or not any("Cargo.lock differs" in line for line in lines):
        failed += 1
        print("self-test: a lock change must be noted and pass")
    print(f"self-test: {len(cases) + 1 - failed} passed, {failed} failed")
    return 1 if failed else 0


def main(argv):
    if len(argv) >= 2 and argv[1] == "self-test":
        return self_test()
    if len(argv) < 3 or argv[1] not in ("compare", "refresh"):
        print(__doc__, file=sys.stderr)
        return 2
    current = parse(argv[2])
    threshold = float(argv[argv.index("--threshold") + 1]) if "--threshold" in argv \
        else THRESHOLD_PCT
    rustc, lock = toolchain(), lock_hash()
    if argv[1] == "refresh":
        refresh(current, rustc, lock)
        return 0
    if not BASELINE.exists():
        print(f"no baseline at {BASELINE}: run benches/instructions.sh --refresh")
        return 1
    baseline = json.loads(BASELINE.read_text())
    print(f"instruction-count gate: threshold {threshold:g} %, baseline {baseline['rustc']}, "
          f"now {rustc}")
    code, lines = compare(baseline, current, rustc, lock, threshold)
    print("\n".join(lines))
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv))
