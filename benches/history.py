#!/usr/bin/env python3
"""Wall-clock history of the criterion benches across versions.

    benches/history.py [--measurement-time S] [--src DIR] [--bench NAME ...] [--plot-only]

Runs the criterion benches of the checkout DIR (default: this one) with a short measurement
time, appends each benchmark's median to benches/history.csv (with the package version, commit,
date and machine), and redraws docs/performance.svg: each benchmark over the recorded points,
normalised to its first point. Then it regenerates the speed-accuracy figure when the checkout
has examples/accuracy_grid.rs (the hook below).

Medians are wall-clock: on a shared machine they move by 10-30 % between runs, so read the
figure for trends and steps, and gate on instruction counts (benches/instructions.sh).
"""

import argparse
import csv
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
HISTORY = ROOT / "benches" / "history.csv"
FIGURE = ROOT / "docs" / "performance.svg"
SUITES = ["se2", "friction", "gaits", "protocol", "dynamics", "sweep"]
COLUMNS = ["version", "commit", "date", "cpu", "cores", "suite", "benchmark", "median_ns",
           "measurement_s"]


def machine():
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return cpu, os.cpu_count() or 0


def package_version(src):
    meta = subprocess.run(["cargo", "metadata", "--no-deps", "--format-version", "1"],
                          cwd=src, check=True, capture_output=True, text=True).stdout
    for pkg in json.loads(meta)["packages"]:
        if pkg["name"] == "nereis":
            return pkg["version"]
    return "unknown"


def git(src, *args):
    return subprocess.run(["git", *args], cwd=src, check=True, capture_output=True,
                          text=True).stdout.strip()


def target_dir(src):
    meta = subprocess.run(["cargo", "metadata", "--no-deps", "--format-version", "1"],
                          cwd=src, check=True, capture_output=True, text=True).stdout
    return Path(json.loads(meta)["target_directory"])


def snapshot(criterion_dir):
    """{estimates.json path: mtime} of every criterion result under `criterion_dir`."""
    return {e: e.stat().st_mtime_ns for e in criterion_dir.glob("**/new/estimates.json")}


def medians(criterion_dir, before):
    """(full id, median ns) of every criterion result written since the snapshot `before`."""
    out = []
    for estimates, mtime in sorted(snapshot(criterion_dir).items()):
        if before.get(estimates) == mtime:
            continue
        bench = estimates.with_name("benchmark.json")
        full_id = json.loads(bench.read_text())["full_id"]
        median = json.loads(estimates.read_text())["median"]["point_estimate"]
        out.append((full_id, median))
    return out


def run_suites(src, suites, measurement):
    """Runs each suite and returns rows (suite, benchmark, median ns)."""
    crit = target_dir(src) / "criterion"
    rows = []
    for suite in suites:
        if not (src / "benches" / f"{suite}.rs").exists():
            print(f"== {suite}: no benches/{suite}.rs in {src}, skipped")
            continue
        print(f"== cargo bench --bench {suite} (measurement {measurement} s)", flush=True)
        before = snapshot(crit)
        subprocess.run(["cargo", "bench", "--bench", suite, "--", "--warm-up-time", "1",
                        "--measurement-time", str(measurement), "--noplot"], cwd=src,
                       check=True)
        rows += [(suite, bid, med) for bid, med in medians(crit, before)]
    return rows


def append(rows, src, measurement):
    cpu, cores = machine()
    version = package_version(src)
    commit = git(src, "rev-parse", "--short", "HEAD")
    date = git(src, "show", "-s", "--format=%cs", "HEAD")
    new = not HISTORY.exists()
    with HISTORY.open("a", newline="") as f:
        w = csv.writer(f)
        if new:
            w.writerow(COLUMNS)
        for suite, bid, med in rows:
            w.writerow([version, commit, date, cpu, cores, suite, bid, f"{med:.1f}", measurement])
    print(f"appended {len(rows)} rows for {version} {commit} ({date}) to {HISTORY}")


def load():
    with HISTORY.open(newline="") as f:
        return list(csv.DictReader(f))


PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2",
           "#17becf", "#7f7f7f", "#bcbd22"]


def esc(s):
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def plot(rows, path):
    """One panel per suite: median / first median of each benchmark, over the points."""
    points, dates = [], {}  # (version, commit), by commit date, then in the order recorded
    for r in rows:
        key = (r["version"], r["commit"])
        if key not in points:
            points.append(key)
            dates[key] = r["date"]
    points.sort(key=lambda k: dates[k])
    suites = [s for s in SUITES if any(r["suite"] == s for r in rows)]
    suites += sorted({r["suite"] for r in rows} - set(suites))
    series = {}  # suite -> bench -> {point index: ratio}
    for s in suites:
        by_bench = {}
        for r in rows:
            if r["suite"] == s:
                by_bench.setdefault(r["benchmark"], {})[points.index(
                    (r["version"], r["commit"]))] = float(r["median_ns"])
        series[s] = by_bench
    pw, ph, legend_w, margin = 300, 200, 390, 50
    cols = 2
    rows_n = (len(suites) + cols - 1) // cols
    cell_w, cell_h = pw + legend_w + margin, ph + 2 * margin
    width, height = cols * cell_w + margin, rows_n * cell_h + 60
    svg = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'font-family="sans-serif" font-size="11">',
           f'<rect width="{width}" height="{height}" fill="white"/>',
           f'<text x="{margin}" y="24" font-size="15">Criterion medians over versions, '
           f'normalised to each benchmark\'s first point (lower is faster)</text>']
    for k, s in enumerate(suites):
        x0 = margin + (k % cols) * cell_w
        y0 = 60 + (k // cols) * cell_h + 20
        ratios = []
        for pts in series[s].values():
            first = pts[min(pts)]
            ratios += [v / first for v in pts.values()]
        lo, hi = min(ratios + [0.8]), max(ratios + [1.2])
        pad = 0.05 * (hi - lo)
        lo, hi = lo - pad, hi + pad

        def xy(i, ratio):
            x = x0 + (pw / 2 if len(points) == 1 else pw * i / (len(points) - 1))
            return x, y0 + ph * (hi - ratio) / (hi - lo)

        svg.append(f'<text x="{x0}" y="{y0 - 8}" font-size="13">{esc(s)}</text>')
        svg.append(f'<rect x="{x0}" y="{y0}" width="{pw}" height="{ph}" fill="none" '
                   f'stroke="#444"/>')
        ticks = (0.8, 0.9, 1.0, 1.1, 1.2) if hi - lo < 1 else (0.5, 1.0, 1.5, 2.0, 3.0, 4.0)
        for tick in ticks:
            if lo <= tick <= hi:
                _, y = xy(0, tick)
                dash = "" if tick == 1.0 else ' stroke-dasharray="3,3"'
                svg.append(f'<line x1="{x0}" y1="{y:.1f}" x2="{x0 + pw}" y2="{y:.1f}" '
                           f'stroke="#bbb"{dash}/>')
                svg.append(f'<text x="{x0 - 4}" y="{y + 4:.1f}" text-anchor="end">'
                           f'{tick:.1f}</text>')
        for i, (version, commit) in enumerate(points):
            x, _ = xy(i, lo)
            svg.append(f'<text x="{x:.1f}" y="{y0 + ph + 14}" text-anchor="middle">'
                       f'{esc(version)}</text>')
            svg.append(f'<text x="{x:.1f}" y="{y0 + ph + 27}" text-anchor="middle" '
                       f'fill="#666">{esc(commit)}</text>')
        for j, (bench, pts) in enumerate(sorted(series[s].items())):
            colour = PALETTE[j % len(PALETTE)]
            first = pts[min(pts)]
            coords = [xy(i, v / first) for i, v in sorted(pts.items())]
            if len(coords) > 1:
                d = " ".join(f"{x:.1f},{y:.1f}" for x, y in coords)
                svg.append(f'<polyline points="{d}" fill="none" stroke="{colour}" '
                           f'stroke-width="1.5"/>')
            for x, y in coords:
                svg.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="2.5" fill="{colour}"/>')
            ly = y0 + 10 + 14 * j
            last = pts[max(pts)]
            svg.append(f'<line x1="{x0 + pw + 10}" y1="{ly - 4}" x2="{x0 + pw + 24}" '
                       f'y2="{ly - 4}" stroke="{colour}" stroke-width="2"/>')
            svg.append(f'<text x="{x0 + pw + 28}" y="{ly}">{esc(bench)} '
                       f'({fmt_ns(first)} to {fmt_ns(last)})</text>')
    svg.append("</svg>")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(svg) + "\n")
    print(f"wrote {path} ({len(points)} points, {len(suites)} suites)")


def fmt_ns(ns):
    for unit, scale in (("s", 1e9), ("ms", 1e6), ("us", 1e3)):
        if ns >= scale:
            return f"{ns / scale:.3g} {unit}"
    return f"{ns:.3g} ns"


def speed_accuracy_hook(src):
    # ---- HOOK: the speed-accuracy figure of the error-controlled simulation ----------------
    # Regenerated with every history point, so accuracy regressions show as speed ones do.
    if (src / "examples" / "accuracy_grid.rs").exists():
        print("== speed-accuracy figure: cargo run --release --example accuracy_grid "
              "-- --speed-accuracy", flush=True)
        subprocess.run(["cargo", "run", "--release", "--example", "accuracy_grid", "--",
                        "--speed-accuracy"], cwd=src, check=True)
    else:
        print("== speed-accuracy figure: skipped (no examples/accuracy_grid.rs in "
              f"{src} yet)")
    # ---- end of HOOK ----------------------------------------------------------------------


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--measurement-time", type=float, default=2.0,
                   help="criterion's measurement time per benchmark, s (default 2)")
    p.add_argument("--src", type=Path, default=ROOT,
                   help="the checkout to measure (default: this one), e.g. an old commit's "
                        "worktree; its rows go to this checkout's history")
    p.add_argument("--bench", action="append", choices=SUITES,
                   help="run only this suite (repeatable; default all)")
    p.add_argument("--plot-only", action="store_true",
                   help="only redraw docs/performance.svg from benches/history.csv")
    args = p.parse_args()
    src = args.src.resolve()
    if not args.plot_only:
        rows = run_suites(src, args.bench or SUITES, args.measurement_time)
        if not rows:
            sys.exit("no criterion results were written")
        append(rows, src, args.measurement_time)
    plot(load(), FIGURE)
    if not args.plot_only:
        speed_accuracy_hook(src)


if __name__ == "__main__":
    main()
