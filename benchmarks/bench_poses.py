"""Greedy camera poses (Algorithm 2) on saved problems: this tree against a git revision.

Run by hand::

    python benchmarks/bench_poses.py --baseline 5c8311a                  # all cases
    python benchmarks/bench_poses.py --baseline 5c8311a --cases bridge bridge_pg
    python benchmarks/bench_poses.py                                      # this tree only

Cases (each problem and path is built once by this tree and saved under ``--out``, then
reused; ``--rebuild`` builds them again):

* ``bridge``: the built-in bridge with the default settings and the path of its default
  optimiser, as ``missionplan plan`` has it;
* ``bridge_pg``, ``beamslab_pg``, ``beamslab10_pg``: the built-in bridge, examples/beamslab.toml
  and beamslab at ``visibility.visible_distance_m = 10`` with the plain-greedy path that
  ``missionplan check`` predicts the sorties from (:func:`missionplan.planning.run.predict_sorties`).

Every case runs ``greedy_poses`` exactly as the plan does (the site's camera, the firmware's
flown-direction map, weights honoured). Each (case, code) pair runs in a fresh process,
the codes alternating from case to case so that both see the same load; the JIT is warmed
on a two-node path of the same problem first (numba's on-disk cache then holds the kernels).
The figure is process CPU seconds (the machine is shared: wall time includes waiting for
other jobs). ``--baseline REF`` exports the ``missionplan`` package of revision ``REF`` with
``git archive`` (as ``bench_ga.py --baseline`` does); geo and exporters, which build only the
direction map, come from the installed package. It prints the CPU seconds of each, their
ratio and whether the poses are identical (a SHA-256 of every array of the result: nodes,
path indices, target faces, directions, angles, faces per pose, faces not seeable).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _baseline import export_revision  # sibling module (the benchmarks run as scripts)

ROOT = Path(__file__).resolve().parents[1]

#: case -> (site file or None for the built-in bridge, overrides, path kind)
CASES: dict[str, tuple[str | None, dict, str]] = {
    "bridge": (None, {}, "plan"),
    "bridge_pg": (None, {}, "plain_greedy"),
    "beamslab_pg": ("examples/beamslab.toml", {}, "plain_greedy"),
    "beamslab10_pg": ("examples/beamslab.toml", {"visibility.visible_distance_m": 10}, "plain_greedy"),
}
POSE_FIELDS = ("path_index", "node", "target_face", "position_m", "direction", "pitch_deg", "yaw_local_deg",
               "faces_indptr", "faces", "not_seeable_faces")


def poses_digest(poses) -> str:  # type: ignore[no-untyped-def]
    """SHA-256 over every array of a :class:`~missionplan.poses.greedy.Poses` (dtype, shape and bytes)."""
    h = hashlib.sha256()
    for name in POSE_FIELDS:
        a = np.ascontiguousarray(getattr(poses, name))
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _site(case: str):  # type: ignore[no-untyped-def]
    from missionplan.site import load_site

    site_file, overrides, _ = CASES[case]
    return load_site(ROOT / site_file if site_file else None, overrides)


def _load_problem(case_dir: Path):  # type: ignore[no-untyped-def]
    from missionplan.visibility.problem import CoverageProblem

    d = dict(np.load(case_dir / "problem.npz"))
    for k, cast in (("takeoff_node", int), ("coverage_target", float), ("top_z_m", float)):
        d[k] = cast(d[k])
    return CoverageProblem(**d), np.load(case_dir / "path.npy")


# --------------------------------------------------------------------------- building the saved problems


def build_case(case: str, out: Path) -> Path:
    """Prepare the site, compute the case's path and save problem.npz and path.npy (this tree)."""
    from missionplan.planning.pipeline import prepare
    from missionplan.planning.run import optimise

    case_dir = out / case
    case_dir.mkdir(parents=True, exist_ok=True)
    site = _site(case)
    t0 = time.perf_counter()
    prep = prepare(site, refuse_unreachable=CASES[case][2] == "plan")
    problem = prep.problem
    if CASES[case][2] == "plan":
        path = np.asarray(optimise(prep).path, np.int32)
    else:
        from missionplan.optimise.solver.engine import plain_greedy_tour

        rng = np.random.default_rng(np.random.SeedSequence(site.seed).spawn(2)[0])  # as predict_sorties
        path = np.asarray(plain_greedy_tour(problem, rng).path, np.int32)
    fields = {f.name: np.asarray(getattr(problem, f.name)) for f in dataclasses.fields(problem) if f.init}
    np.savez(case_dir / "problem.npz", **fields)
    np.save(case_dir / "path.npy", path)
    print(f"{case}: {problem.n_faces} faces, {problem.n_nodes} viewpoints, {len(problem.vis_faces)} visible pairs, "
          f"path of {len(path)} points ({len(np.unique(path))} distinct); built in {time.perf_counter() - t0:.0f} s",
          flush=True)
    return case_dir


# --------------------------------------------------------------------------- worker (one run, fresh process)


def worker(args: argparse.Namespace) -> None:
    """Greedy poses of one case with the ``missionplan`` of ``args.tree`` (None: the installed one); one JSON line."""
    if args.tree:
        sys.path.insert(0, args.tree)
    import missionplan
    from missionplan.planning.run import flown_direction_map, frame_of
    from missionplan.poses.greedy import greedy_poses

    if args.tree and not Path(missionplan.__file__).resolve().is_relative_to(Path(args.tree).resolve()):
        raise SystemExit(f"imported {missionplan.__file__}, not the tree {args.tree}")
    site = _site(args.case)
    problem, path = _load_problem(Path(args.case_dir))
    dmap = flown_direction_map(frame_of(site), site.mission)
    greedy_poses(problem, path[:2], site.camera, direction_map=dmap)  # JIT warm-up (or cache load)
    t, c = time.perf_counter(), time.process_time()
    poses = greedy_poses(problem, path, site.camera, direction_map=dmap)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    print(json.dumps({"case": args.case, "cpu_seconds": cpu, "seconds": wall, "poses": poses.n_poses,
                      "digest": poses_digest(poses), "load": os.getloadavg()[0]}))


def run_worker(tree: Path | None, case: str, case_dir: Path) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--case", case, "--case-dir", str(case_dir)]
    if tree is not None:
        cmd += ["--tree", str(tree)]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=tempfile.gettempdir(), env=env)
    if done.returncode != 0:
        raise SystemExit(f"worker {case} ({tree or 'this tree'}) failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


# --------------------------------------------------------------------------- main


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--baseline", default=None, metavar="REF", help="git revision to compare with (fresh processes)")
    ap.add_argument("--out", default="out/bench_poses")
    ap.add_argument("--rebuild", action="store_true", help="build the saved problems again")
    ap.add_argument("--build-only", action="store_true", help="only build the saved problems")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--tree", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--case", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--case-dir", dest="case_dir", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(args)
        return
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    dirs = {}
    for case in args.cases:
        d = out / case
        dirs[case] = d if (d / "path.npy").exists() and not args.rebuild else build_case(case, out)
    if args.build_only:
        return
    codes: list[tuple[str, Path | None]] = [("this tree", ROOT)]
    if args.baseline:
        sha, tree = export_revision(args.baseline, out)
        codes = [(f"baseline {sha}", tree)] + codes
    rows: dict[str, dict[str, dict]] = {}
    for k, case in enumerate(args.cases):
        rows[case] = {}
        for name, tree in (codes if k % 2 == 0 else codes[::-1]):
            r = run_worker(tree, case, dirs[case])
            rows[case][name] = r
            print(f"{case:14s} {name:24s} {r['poses']:6d} poses  CPU {r['cpu_seconds']:8.2f} s  "
                  f"wall {r['seconds']:8.2f} s  load {r['load']:4.1f}", flush=True)
    print()
    if args.baseline:
        base = codes[0][0]
        print(f"| case | {base} CPU s | this tree CPU s | ratio (baseline / this) | identical poses |")
        print("|---|---|---|---|---|")
        for case in args.cases:
            b, n = rows[case][base], rows[case]["this tree"]
            print(f"| {case} | {b['cpu_seconds']:.2f} | {n['cpu_seconds']:.2f} | "
                  f"{b['cpu_seconds'] / max(n['cpu_seconds'], 1e-9):.1f} x | "
                  f"{'yes' if b['digest'] == n['digest'] else 'NO'} ({n['poses']} poses) |")
    (out / "bench_poses.json").write_text(json.dumps(rows, indent=1))
    print(f"wrote {out / 'bench_poses.json'}")


if __name__ == "__main__":
    main()
