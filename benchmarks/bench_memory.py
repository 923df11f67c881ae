"""Peak memory of ``missionplan check`` per stage, each case in a fresh process.

Run::

    /work/venv/bin/python benchmarks/bench_memory.py [--cases beamslab truss truss27k bridge01]

Cases (the issue 9 item 6 commands; target: each under 2 GB peak RSS at 10 m):

* ``beamslab``: ``missionplan check examples/beamslab.toml --set visibility.visible_distance_m=10``
* ``truss``: ``missionplan check examples/truss.toml --set visibility.visible_distance_m=10``
* ``truss27k``: the truss remeshed at 0.4 m (27,008 faces, the footbridge of the issue) at 10 m
* ``bridge01``: the built-in bridge at ``grid.interval_m = 0.1`` (must be refused, with the estimate,
  before the visibility matrix is built)

For each case the child's peak RSS (``wait4``) is printed with the peak after each
stage as ``check.json`` records it (``peak_rss_mb``: the process peak at the end of
the stage), the visibility stage's own estimate and budget, and its exit code.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "examples"
CASES = {
    "beamslab": [str(EX / "beamslab.toml"), "--set", "visibility.visible_distance_m=10"],
    "truss": [str(EX / "truss.toml"), "--set", "visibility.visible_distance_m=10"],
    "truss27k": [str(EX / "truss.toml"), "--set", "visibility.visible_distance_m=10",
                 "--set", "model.remesh_max_edge_m=0.4"],
    "bridge01": ["--set", "grid.interval_m=0.1"],
}
TARGET_MB = 2048.0


def run(name: str) -> dict:
    out = Path(tempfile.mkdtemp(prefix=f"bench_memory_{name}_"))
    cmd = [sys.executable, "-m", "missionplan.cli", "check", *CASES[name], "--out", str(out / "o"), "-q"]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(proc.pid, 0)
    stdout, stderr = proc.stdout.read(), proc.stderr.read()  # type: ignore[union-attr]
    wall = time.perf_counter() - t0
    code = os.waitstatus_to_exitcode(status)
    peak_mb = usage.ru_maxrss / 1024.0
    rep = {}
    f = out / "o" / "check.json"
    if f.exists():
        rep = json.loads(f.read_text())
    print(f"\n== {name}: exit {code}, {wall:.1f} s wall, {usage.ru_utime + usage.ru_stime:.1f} s CPU, "
          f"peak RSS {peak_mb:,.0f} MB (target < {TARGET_MB:,.0f} MB: {'met' if peak_mb < TARGET_MB else 'MISSED'})")
    print("   " + " ".join(cmd[2:]))
    for stage, mb in rep.get("peak_rss_mb", {}).items():
        print(f"   after {stage:<20s} {mb:8,.0f} MB   ({rep['seconds'][stage]:.2f} s)")
    geo = max((mb for st, mb in rep.get("peak_rss_mb", {}).items() if st in ("load", "grid", "visibility")),
              default=0.0)
    if geo:
        print(f"   geometry stages (load, grid, visibility) peak at {geo:,.0f} MB (target < {TARGET_MB:,.0f} MB: "
              f"{'met' if geo < TARGET_MB else 'MISSED'}); the process peak of {peak_mb:,.0f} MB is reached "
              f"{'after them (check.json copies the last figure for later stages)' if peak_mb > geo + 64 else 'in them'}")
    vs = rep.get("visibility_stats", {})
    if vs:
        print(f"   visibility: {rep['faces']:,} faces, {rep['free_viewpoints']:,} free points, "
              f"{vs['candidate_pairs']:,} candidate pairs, {vs['visible_pairs']:,} visible; estimate "
              f"{vs['memory_estimate_mb']:,.0f} MiB of a {vs['memory_budget_mb']:,.0f} MiB budget, blocks of "
              f"{vs['chunk_pairs']:,} pairs; achievable {rep['achievable_coverage'] * 100:.2f} %")
    err = [ln for ln in stderr.splitlines() if ln.startswith("error:")]
    if err:
        print("   " + err[-1])
    return {"name": name, "code": code, "peak_mb": peak_mb, "stages": rep.get("peak_rss_mb", {})}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    args = ap.parse_args()
    res = [run(c) for c in args.cases]
    print("\nsummary: peak RSS per case (fresh process each)")
    for r in res:
        st = ", ".join(f"{k} {v:,.0f}" for k, v in r["stages"].items())
        print(f"  {r['name']:<10s} exit {r['code']}  peak {r['peak_mb']:8,.0f} MB  [{st}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
