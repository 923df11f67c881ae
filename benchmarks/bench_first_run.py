"""The first run after install against a warm one: cold and warm numba cache, per command.

Each case runs in fresh processes with ``NUMBA_CACHE_DIR`` pointing at an empty
temporary folder: the first run compiles every kernel it calls (a fresh
install), the second one, in the same folder, loads them from the cache.

    python benchmarks/bench_first_run.py                       # plan, plan --method ga, check; 2 repeats
    python benchmarks/bench_first_run.py --cases plan --repeat 3
    python benchmarks/bench_first_run.py --json /tmp/first_run.json

Prints per run: wall seconds and process CPU seconds (user + system of the
child, from ``wait4``), the 1-minute load average when it started, wall and
CPU seconds per stage (start-up and imports; ``load``, ``grid``,
``visibility`` from the pipeline's stage log; ``rest``: the optimiser, the
poses and the files written), the time spent compiling (outermost numba
``numba:compile`` events: only cache misses raise them) with the number of
kernels compiled, and per case the ratio cold / warm of the medians (wall and
CPU) against the target of issue 12 (at most 2).

The machine is shared: CPU seconds are the steadier figure; the load average
tells how much other jobs were running (2 cores here).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_RATIO = 2.0

CASES: dict[str, list[str]] = {
    "plan": ["plan", "-q", "--no-report"],
    "plan-ga": ["plan", "--method", "ga", "-q", "--no-report"],
    "check": ["check", "-q"],
}

# Runs inside the child: records the compile events and the pipeline's stages, then calls the CLI.
_HARNESS = r"""
import atexit, json, logging, os, sys, time
t_start = (time.perf_counter(), time.process_time())
import numba.core.event as ev

state = {"depth": 0, "compile_wall": 0.0, "compile_cpu": 0.0, "top": [], "all": []}

class _Compiles(ev.Listener):
    def on_start(self, event):
        d = event.data["dispatcher"]
        state["all"].append(d.py_func.__module__.rsplit(".", 1)[-1] + "." + d.py_func.__name__)
        if state["depth"] == 0:
            state["t0"] = (time.perf_counter(), time.process_time())
            state["top"].append(state["all"][-1])
        state["depth"] += 1
    def on_end(self, event):
        state["depth"] -= 1
        if state["depth"] == 0:
            state["compile_wall"] += time.perf_counter() - state["t0"][0]
            state["compile_cpu"] += time.process_time() - state["t0"][1]

ev.register("numba:compile", _Compiles())

stages = []
class _Stages(logging.Handler):
    def emit(self, record):
        msg = record.getMessage()
        now = (time.perf_counter(), time.process_time())
        if msg.startswith("stage ") and msg.endswith(" ..."):
            stages.append([msg[6:-4], now, None])
        elif msg.startswith("stage ") and " done in " in msg and stages:
            stages[-1][2] = now

lg = logging.getLogger("missionplan.planning.pipeline")
lg.setLevel(logging.INFO)
lg.addHandler(_Stages())
lg.propagate = False

def _dump():
    end = (time.perf_counter(), time.process_time())
    rows = []
    prev = t_start
    if stages:
        rows.append(["start-up", stages[0][1][0] - t_start[0], stages[0][1][1] - t_start[1]])
    for name, a, b in stages:
        b = b or end
        rows.append([name, b[0] - a[0], b[1] - a[1]])
        prev = b
    rows.append(["rest", end[0] - prev[0], end[1] - prev[1]])
    out = {"stages": rows, "compile_wall_s": state["compile_wall"], "compile_cpu_s": state["compile_cpu"],
           "compiled_top": state["top"], "compiled_all": state["all"]}
    with open(os.environ["MP_BENCH_OUT"], "w") as f:
        json.dump(out, f)

atexit.register(_dump)
from missionplan.cli import main
rc = main(sys.argv[1:])
sys.exit(rc)
"""


def loadavg() -> float:
    return os.getloadavg()[0]


def run_once(args: list[str], cache_dir: Path, work: Path, tag: str) -> dict:
    """One fresh process: wall, CPU (user + sys from wait4), load average, stages, compile time."""
    out_json = work / f"{tag}.json"
    env = dict(os.environ)
    env["NUMBA_CACHE_DIR"] = str(cache_dir)
    env["MP_BENCH_OUT"] = str(out_json)
    env.setdefault("NUMBA_THREADING_LAYER", "workqueue")  # what `missionplan` sets before numba loads
    env.pop("NUMBA_DISABLE_JIT", None)
    cmd = [sys.executable, "-c", _HARNESS, *args, "--out", str(work / f"out_{tag}")]
    la = loadavg()
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, status, ru = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    stdout = proc.stdout.read() if proc.stdout else ""
    stderr = proc.stderr.read() if proc.stderr else ""
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode not in (0, 3):
        raise SystemExit(f"{' '.join(args)} failed ({proc.returncode}):\n{stdout}\n{stderr}")
    rec = json.loads(out_json.read_text()) if out_json.exists() else {}
    rec.update(wall_s=wall, cpu_s=ru.ru_utime + ru.ru_stime, load1=la, rc=proc.returncode,
               stderr_lines=[ln for ln in stderr.splitlines() if ln.strip()][:5])
    return rec


def fmt_stages(rec: dict) -> str:
    return "  ".join(f"{n} {w:.1f}/{c:.1f}" for n, w, c in rec.get("stages", []))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", default="plan,plan-ga,check", help=f"comma list of {', '.join(CASES)}")
    ap.add_argument("--repeat", type=int, default=2, help="cold + warm pairs per case (a new empty cache each)")
    ap.add_argument("--warm", type=int, default=1, help="warm runs after each cold one")
    ap.add_argument("--json", type=Path, help="write every run's figures here")
    ns = ap.parse_args(argv)
    cases = [c.strip() for c in ns.cases.split(",") if c.strip()]
    for c in cases:
        if c not in CASES:
            ap.error(f"unknown case {c!r}; choose from {', '.join(CASES)}")
    results: dict[str, dict[str, list[dict]]] = {}
    print(f"# python {sys.version.split()[0]}, {os.cpu_count()} cores; target: cold <= {TARGET_RATIO:g} x warm")
    print("# per run: wall s / CPU s, load1 at start; stages as name wall/CPU; compile: wall/CPU s (kernels)")
    with tempfile.TemporaryDirectory(prefix="mp_first_run_") as tmp:
        work = Path(tmp)
        for case in cases:
            res = results.setdefault(case, {"cold": [], "warm": []})
            for rep in range(ns.repeat):
                cache = work / f"cache_{case}_{rep}"
                cache.mkdir()
                for kind, n in (("cold", 1), ("warm", ns.warm)):
                    for k in range(n):
                        rec = run_once(CASES[case], cache, work, f"{case}_{rep}_{kind}{k}")
                        res[kind].append(rec)
                        print(f"{case:8s} {kind}  wall {rec['wall_s']:6.1f}  CPU {rec['cpu_s']:6.1f}  "
                              f"load1 {rec['load1']:4.1f}  compile {rec.get('compile_wall_s', 0):5.1f}/"
                              f"{rec.get('compile_cpu_s', 0):5.1f} ({len(rec.get('compiled_top', []))})  "
                              f"| {fmt_stages(rec)}", flush=True)
    print()
    print(f"{'case':8s}  {'cold wall':>9s} {'warm wall':>9s} {'ratio':>6s}   {'cold CPU':>8s} {'warm CPU':>8s} "
          f"{'ratio':>6s}   target <= {TARGET_RATIO:g}")
    worst = 0.0
    for case, res in results.items():
        cw = statistics.median(r["wall_s"] for r in res["cold"])
        ww = statistics.median(r["wall_s"] for r in res["warm"])
        cc = statistics.median(r["cpu_s"] for r in res["cold"])
        wc = statistics.median(r["cpu_s"] for r in res["warm"])
        rw, rc = cw / ww, cc / wc
        worst = max(worst, rc)
        ok = "ok" if rc <= TARGET_RATIO else "OVER"
        print(f"{case:8s}  {cw:9.1f} {ww:9.1f} {rw:6.2f}   {cc:8.1f} {wc:8.1f} {rc:6.2f}   {ok} (CPU)")
        comp = sorted({k for r in res["cold"] for k in r.get("compiled_top", [])})
        print(f"          compiled on the cold run ({len(comp)} top-level): {', '.join(comp)}")
        again = sorted({k for r in res["warm"] for k in r.get("compiled_top", [])})
        if again:
            print(f"          compiled AGAIN on a warm run: {', '.join(again)}")
    if ns.json:
        ns.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
