"""The ``missionplan`` command line: the one place that wires missionplan, geo and exporters.

Subcommands: ``check``, ``plan``, ``export``, ``upload``, ``validate``, ``view``, ``sweep``,
``save-bridge``. Every user error is one line on stderr and exit code 2; no
traceback, no partial file.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Any, Sequence

__all__ = ["main"]

log = logging.getLogger("missionplan")

EXIT_USER_ERROR = 2
EXIT_INTERRUPTED = 130


def _site_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("site", nargs="?", default=None,
                   help="site file (TOML); omit for the built-in reference bridge with default settings")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="TABLE.KEY=VALUE",
                   help="override any site-file value, e.g. --set grid.interval_m=0.5 (repeatable; values are TOML)")
    p.add_argument("--seed", type=int, help="random seed (same as --set seed=N)")
    p.add_argument("--preset", choices=["paper"],
                   help="named settings under the site file's own: 'paper' = the paper's Table 1 and Table 2 "
                        "baseline (same as --set preset=\"paper\")")
    p.add_argument("--out", help="output folder (same as --set output.dir=DIR)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress output, only the summary")
    p.add_argument("--verbose", "-v", action="store_true", help="log every stage")


def _build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="missionplan",
        description="Plan drone inspection missions of structures (viewpoint grid, visibility, GA / cover-and-tour, "
                    "camera poses) and export them as MAVLink missions.",
    )
    parser.add_argument("--version", action="version", version=f"missionplan {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("check", help="load the model, build the viewpoint space and visibility, report what is reachable")
    _site_args(p)

    p = sub.add_parser("plan", help="plan the path and camera poses; write plan.json, the mission files and the report")
    _site_args(p)
    p.add_argument("--method", choices=["ga", "cover_tour"], help="path optimiser (optimizer.method)")
    p.add_argument("--coverage", type=float, help="coverage target (coverage.target)")
    p.add_argument("--population", type=int, help="GA population (optimizer.ga.population)")
    p.add_argument("--generations", type=int, help="GA generations (optimizer.ga.generations)")
    p.add_argument("--ier", type=float, help="GA individual evolution rate (optimizer.ga.ier)")
    p.add_argument("--ger", type=float, help="GA gene evolution rate (optimizer.ga.ger)")
    p.add_argument("--tournament", type=int, help="GA tournament size (optimizer.ga.tournament)")
    p.add_argument("--firmware", choices=["ardupilot", "px4"], help="mission firmware profile (mission.firmware)")
    p.add_argument("--no-export", action="store_true", help="write plan.json only, no mission files")
    p.add_argument("--no-report", action="store_true", help="skip report.html and the PNG plots")

    p = sub.add_parser("export", help="write the sorties' mission_sortie*.plan / .waypoints from an existing plan.json")
    p.add_argument("dir", help="output folder holding plan.json")
    p.add_argument("--format", choices=["plan", "waypoints", "all"], default="all")
    p.add_argument("--firmware", choices=["ardupilot", "px4"])
    p.add_argument("--allow-incomplete", action="store_true",
                   help="export a plan below its coverage target (its files stay marked _INCOMPLETE)")
    p.add_argument("--quiet", "-q", action="store_true")
    p.add_argument("--verbose", "-v", action="store_true")

    p = sub.add_parser("upload", help="upload the mission of an output folder to an autopilot over MAVSDK MissionRaw")
    p.add_argument("dir", help="output folder holding plan.json")
    p.add_argument("--connect", help="MAVLink URL, e.g. udpin://0.0.0.0:14550 or tcpout://127.0.0.1:5760")
    p.add_argument("--firmware", choices=["ardupilot", "px4"])
    p.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the vehicle and each step")
    p.add_argument("--dry-run", action="store_true", help="build and validate the mission without connecting")
    p.add_argument("--allow-incomplete", action="store_true", help="upload a plan below its coverage target")
    p.add_argument("--sortie", "--part", dest="sortie", type=int,
                   help="which sortie to upload when the plan has several (1-based)")
    p.add_argument("--quiet", "-q", action="store_true")
    p.add_argument("--verbose", "-v", action="store_true")

    p = sub.add_parser("validate", help="validate a .plan or .waypoints file against a site's structure and limits")
    p.add_argument("mission", help="mission file (.plan or .waypoints), e.g. edited in QGroundControl")
    _site_args(p)
    p.add_argument("--firmware", choices=["ardupilot", "px4"])

    p = sub.add_parser("view", help="write report.html and the PNG plots from an existing plan.json")
    p.add_argument("dir", help="output folder holding plan.json and scene.npz")
    p.add_argument("--quiet", "-q", action="store_true")
    p.add_argument("--verbose", "-v", action="store_true")

    p = sub.add_parser("save-bridge", help="save the built-in reference bridge as a mesh file (obj, stl, ply, off, glb)")
    p.add_argument("path", help="file to write; the extension picks the format")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="bridge parameter, e.g. --set deck_width_m=10 (keys of [model.bridge])")
    p.add_argument("--ground", action="store_true", help="include the ground plane")
    p.add_argument("--overwrite", action="store_true", help="replace an existing file")
    p.add_argument("--quiet", "-q", action="store_true")
    p.add_argument("--verbose", "-v", action="store_true")

    from .sweep import command as sweep_command

    sweep_command.add_parser(sub)
    return parser


def _setup_logging(args: argparse.Namespace) -> None:
    level = logging.WARNING if getattr(args, "quiet", False) else (
        logging.DEBUG if getattr(args, "verbose", False) else logging.WARNING)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    # Library warnings (numpy RuntimeWarnings while trimesh parses a broken file, ...) go to the log:
    # shown with --verbose, never mixed into the one-line error a user gets otherwise.
    logging.captureWarnings(True)
    logging.getLogger("py.warnings").setLevel(logging.DEBUG if getattr(args, "verbose", False) else logging.ERROR)
    if getattr(args, "verbose", False):
        logging.getLogger("missionplan").setLevel(logging.INFO)


def _load_site(args: argparse.Namespace, extra: dict[str, Any] | None = None):  # type: ignore[no-untyped-def]
    from .site import load_site

    overrides: dict[str, Any] = {}
    from .settings import parse_value

    for item in args.overrides:
        if "=" not in item:
            from .errors import ConfigError

            raise ConfigError(f"--set {item!r}: expected TABLE.KEY=VALUE, e.g. --set grid.interval_m=0.5")
        k, v = item.split("=", 1)
        overrides[k.strip()] = parse_value(v.strip())
    if getattr(args, "seed", None) is not None:
        overrides["seed"] = args.seed
    if getattr(args, "preset", None):
        overrides["preset"] = args.preset
    if getattr(args, "out", None):
        overrides["output.dir"] = str(Path(args.out).resolve())
    for k, v in (extra or {}).items():
        if v is not None:
            overrides[k] = v
    return load_site(args.site, overrides)


def _stage_progress(quiet: bool):  # type: ignore[no-untyped-def]
    if quiet:
        return None
    last: dict[str, int] = {}

    def progress(stage: str, fraction: float) -> None:
        pct = int(fraction * 100)
        if last.get(stage) == pct:
            return
        last[stage] = pct
        sys.stderr.write(f"\r{stage:<28s} {pct:3d}%")
        if fraction >= 1.0:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return progress


def _fmt_table(rows: list[tuple[str, str]]) -> str:
    w = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{w}}  {v}" for k, v in rows)


def cmd_check(args: argparse.Namespace) -> int:
    from .io import write_json_atomic
    from .pipeline import check_report, prepare

    from .plan_commands import _check_output_dir

    site = _load_site(args)
    _check_output_dir(site.output_dir())
    prep = prepare(site, progress=_stage_progress(args.quiet))
    rep = check_report(prep)
    rows = [
        ("site", rep["site_name"]),
        ("target faces", f"{rep['faces']:,}"),
        ("target area", f"{rep['area_m2']:,.1f} m2"),
        ("grid points", f"{rep['grid_points']:,}"),
        ("free viewpoints", f"{rep['free_viewpoints']:,} (reachable from takeoff)"),
        ("graph edges", f"{rep['edges']:,}"),
        ("visible pairs", f"{rep['visible_pairs']:,}"),
        ("achievable coverage", f"{rep['achievable_coverage'] * 100:.2f} %"),
        ("coverage target", f"{rep['coverage_target_absolute'] * 100:.2f} % "
                            f"({rep['coverage_mode']}; {'reachable' if rep['target_reachable'] else 'NOT reachable'})"),
        ("never visible", f"{rep['never_visible_area_m2']:,.2f} m2 ({rep['never_visible_faces']:,} faces)"),
    ]
    for reason, area in rep["unreachable_area_m2_by_reason"].items():
        rows.append((f"  unreachable: {reason.replace('_', ' ')}", f"{area:,.2f} m2"))
    if rep.get("back_side_faces"):
        rows.append(("seen only from the back", f"{rep['back_side_area_m2']:,.2f} m2 ({rep['back_side_faces']:,} faces; "
                                                f"normals probably flipped): set model.orient_normals = \"viewpoints\" "
                                                f"to re-orient them (achievable "
                                                f"{rep['achievable_if_reoriented'] * 100:.2f} %)"))
    if rep.get("reoriented_faces"):
        rows.append(("re-oriented to viewpoints", f"{rep['reoriented_area_m2']:,.2f} m2 ({rep['reoriented_faces']:,} faces, "
                                                  f"model.orient_normals = \"viewpoints\")"))
    if rep["target_reachable"]:
        from .plan_commands import _frame_for, predict_sorties

        import time as _time

        t0 = _time.perf_counter()
        pred = predict_sorties(prep, _frame_for(site))
        rep["seconds"]["sortie prediction"] = _time.perf_counter() - t0
        import resource

        rep["peak_rss_mb"]["sortie prediction"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        rep["predicted"] = pred
        rows.append(("predicted sorties", f"{pred['sorties']} (at most {pred['sortie_time_limit_s'] / 60:.1f} min and "
                                          f"{pred['sortie_item_limit']} items each; {pred['flight_time_s'] / 60:.1f} min "
                                          f"of flight, {pred['poses']} poses, {pred['mission_items']} items in all)"))
        rows.append(("  prediction from", pred["basis"]))
    for stage, sec in rep["seconds"].items():
        rows.append((f"time {stage}", f"{sec:.2f} s (peak memory {rep['peak_rss_mb'][stage]:,.0f} MB)"))
    rows.append(("time total", f"{sum(rep['seconds'].values()):.2f} s"))
    out_dir = site.output_dir()
    path = write_json_atomic(out_dir / "check.json", rep)
    rows.append(("written", str(path)))
    print(_fmt_table(rows))
    return 0


def cmd_save_bridge(args: argparse.Namespace) -> int:
    from .bridge import BridgeParams, build_reference_bridge, save_mesh
    from .settings import from_table, parse_value

    table = {}
    for item in args.overrides:
        if "=" not in item:
            from .errors import ConfigError

            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. --set deck_width_m=10")
        k, v = item.split("=", 1)
        table[k.strip()] = parse_value(v.strip())
    params = from_table(BridgeParams, table, "model.bridge")
    if Path(args.path).exists() and not args.overwrite:
        from .errors import MeshError

        raise MeshError(f"cannot save mesh to {args.path}: the file exists; pass --overwrite to replace it")
    meshes = build_reference_bridge(params)
    mesh = meshes.target
    if args.ground:
        import trimesh

        mesh = trimesh.util.concatenate([meshes.target, meshes.ground])
    path = save_mesh(mesh, Path(args.path), overwrite=args.overwrite)
    print(f"wrote {path} ({len(mesh.faces):,} faces)")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep.command import run

    return run(args)


COMMANDS = {
    "check": cmd_check,
    "save-bridge": cmd_save_bridge,
    "sweep": cmd_sweep,
}


def _user_errors() -> tuple[type[BaseException], ...]:
    from .errors import PlannerError

    errs: list[type[BaseException]] = [PlannerError]
    try:
        from geo.errors import GeoreferenceError

        errs.append(GeoreferenceError)
    except ImportError:  # pragma: no cover - geo is part of this distribution
        pass
    try:
        from exporters.errors import ExportError

        errs.append(ExportError)
    except ImportError:  # pragma: no cover
        pass
    return tuple(errs)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``missionplan`` console command; returns the exit code."""
    import os

    # numba's default OpenMP layer spin-waits between parallel regions, which made the GA 3-4x
    # slower on a loaded 2-core machine; the work-queue layer gives identical results (set
    # before numba is first imported; a user's own setting wins).
    os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")
    parser = _build_parser()
    args = parser.parse_args(argv)
    _setup_logging(args)
    try:
        from . import plan_commands  # noqa: F401  (registers plan/export/upload/validate/view)
    except ImportError:
        pass
    handler = COMMANDS.get(args.command)
    if handler is None:
        print(f"error: the '{args.command}' command is not available in this build", file=sys.stderr)
        return EXIT_USER_ERROR
    try:
        return handler(args)
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except _user_errors() as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except MemoryError:
        print("error: out of memory; use a coarser grid (grid.interval_m) or a smaller model", file=sys.stderr)
        return EXIT_USER_ERROR


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
