"""Every gimbal upper pitch limit plans the built-in bridge (issue 16, item 1).

Run::

    /work/venv/bin/python benchmarks/bench_pitch_limits.py [--step 5] [--pointing stop] [--json FILE]

For ``camera.pitch_max_deg`` from 90 down to -90 (``--step`` degrees) it runs ``missionplan plan
--set camera.pitch_max_deg=L`` on the built-in bridge in a fresh folder, and prints per limit: the
exit code (0 complete, 3 incomplete: the gimbal cannot see enough of the structure), the coverage
achievable with that gimbal and achieved by the poses, the poses, sorties, estimated minutes, the
highest pose pitch, and whether every mission validates again from the written files (``missionplan
validate FILE`` per .waypoints file, which re-reads it with pymavlink and checks every leg against the site). Any other exit code, a pose
above the limit or a mission that does not validate is a failure (exit 1). About 40 s a limit on two
idle cores.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def plan_at(limit_deg: int, out: Path, pointing: str) -> dict:
    cmd = [sys.executable, "-m", "missionplan.cli", "plan", "--out", str(out), "-q", "--no-report",
           "--set", f"camera.pitch_max_deg={limit_deg}", "--set", f"mission.pointing={pointing}"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    row: dict = {"limit_deg": limit_deg, "exit": proc.returncode, "seconds": time.perf_counter() - t0}
    if proc.returncode not in (0, 3):
        row["error"] = proc.stderr.strip().splitlines()[-1:] or ["(no message)"]
        return row
    plan = json.loads((out / "plan.json").read_text())
    pitches = [p["pitch_deg"] for p in plan["poses"]]
    c, sm = plan["coverage"], plan["summary"]
    row.update(achievable=c["achievable"], by_poses=c["achieved_by_poses"], target=c["target_absolute"],
               poses=len(pitches), sorties=len(plan["sorties"]), minutes=sm["estimated_flight_time_s"] / 60.0,
               max_pitch=max(pitches) if pitches else None, reason=plan.get("incomplete_reason"))
    row["validate_exit"] = 0
    files = sorted(out.glob("mission_sortie*.waypoints"))
    if not files:
        row["validate_exit"], row["validate_error"] = -1, ["no mission file written"]
    for f in files:                  # each file re-read (pymavlink) and checked against the site, leg by leg
        val = subprocess.run([sys.executable, "-m", "missionplan.cli", "validate", str(f), "-q",
                              "--set", f"camera.pitch_max_deg={limit_deg}", "--set", f"mission.pointing={pointing}"],
                             capture_output=True, text=True)
        if val.returncode != 0:
            row["validate_exit"] = val.returncode
            row["validate_error"] = (val.stderr or val.stdout).strip().splitlines()[-1:]
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--step", type=int, default=5)
    ap.add_argument("--pointing", default="stop", choices=["stop", "approach"])
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    rows, bad = [], 0
    print(" limit  exit  achievable  by poses  target  poses  sorties   min  max pitch  validate  s")
    with tempfile.TemporaryDirectory(prefix="pitchlim-") as tmp:
        for limit in range(90, -91, -args.step):
            r = plan_at(limit, Path(tmp) / f"L{limit}", args.pointing)
            rows.append(r)
            ok = r["exit"] in (0, 3) and r.get("validate_exit") == 0 and (
                r.get("max_pitch") is None or r["max_pitch"] <= limit)
            bad += not ok
            if "error" in r:
                print(f"{limit:6d}  {r['exit']:4d}  FAILED: {r['error'][0]}")
                continue
            mp = "-" if r["max_pitch"] is None else f"{r['max_pitch']:.0f}"
            print(f"{limit:6d}  {r['exit']:4d}  {r['achievable'] * 100:9.2f}%  {r['by_poses'] * 100:7.2f}%  "
                  f"{r['target'] * 100:5.1f}%  {r['poses']:5d}  {r['sorties']:7d}  {r['minutes']:5.1f}  {mp:>9}  "
                  f"{'ok' if r['validate_exit'] == 0 else 'FAILED':>8}  {r['seconds']:.0f}"
                  + ("" if ok else "   <-- FAILED"))
    print(f"\n{len(rows) - bad} of {len(rows)} limits plan and validate")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
