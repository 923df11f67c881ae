"""The ``plan``, ``export``, ``upload``, ``validate`` and ``view`` commands.

Application layer: the only module (with :mod:`missionplan.cli`) that wires the
planning stages, ``geo`` and ``exporters`` together.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .cli import COMMANDS, _fmt_table, _load_site, _stage_progress
from .errors import PlanFileError, PlannerError
from .io import is_project_file, staged_folder, unkeepable_entries, write_json_atomic, write_npz_atomic
from .planfile import FORMAT, FORMAT_VERSION, OptimiserOutcome, clean_for_json, polyline_length_m, read_plan

log = logging.getLogger(__name__)

__all__ = ["run_plan", "optimise", "build_plan_dict", "missions_for_plan", "mission_file_names", "predict_sorties",
           "flown_direction_map"]


class _StopFlag:
    """Set by Ctrl-C while the optimiser runs: it stops cleanly and the best plan so far is written."""

    def __init__(self) -> None:
        self.stop = False

    def __call__(self) -> bool:
        return self.stop


def _progress_bar(total: int, quiet: bool, label: str):  # type: ignore[no-untyped-def]
    if quiet:
        return None, (lambda: None)
    from tqdm import tqdm

    bar = tqdm(total=total, desc=label, unit="gen", file=sys.stderr, dynamic_ncols=True, leave=True)
    return bar, bar.close


def optimise(prep, quiet: bool = True, should_stop: Callable[[], bool] | None = None) -> OptimiserOutcome:  # type: ignore[no-untyped-def]
    """Run the site's path optimiser on the prepared problem."""
    site = prep.site
    seeds = np.random.SeedSequence(site.seed).spawn(2)
    rng = np.random.default_rng(seeds[0])
    method = site.optimizer.method
    if method == "ga":
        from .ga.engine import GeneticPlanner

        cfg = site.optimizer.ga
        bar, close = _progress_bar(cfg.generations, quiet, "GA")

        def cb(gen: int, best_length_m: float, best_coverage: float) -> None:
            if bar is not None:
                bar.set_postfix_str(f"best {best_length_m:.1f} m, coverage {best_coverage * 100:.2f}%")
                bar.update(1)

        try:
            res = GeneticPlanner(cfg).run(prep.problem, rng, callback=cb, should_stop=should_stop)
        finally:
            close()
        hist = {k: [float(x) for x in np.asarray(v)] for k, v in res.history.items()}
        hist.setdefault("generation", list(range(len(next(iter(hist.values()), [])))))
        return OptimiserOutcome("ga", np.asarray(res.best_path, np.int32), hist, bool(res.interrupted),
                                {"generations_run": int(res.generations_run)})
    from .solver.engine import solve_cover_tour

    cfg = site.optimizer.cover_tour
    last = {"stage": None}

    def cb2(stage: str, fraction: float, best_length_m: float) -> None:
        if quiet:
            return
        if stage != last["stage"]:
            if last["stage"] is not None:
                sys.stderr.write("\n")
            last["stage"] = stage
        sys.stderr.write(f"\r{stage:<24s} {fraction * 100:5.1f}%  best {best_length_m:8.1f} m")
        sys.stderr.flush()

    res = solve_cover_tour(prep.problem, cfg, rng, callback=cb2, should_stop=should_stop)
    if not quiet:
        sys.stderr.write("\n")
    history = {"step": [str(s) for s, _ in res.history], "best_length_m": [float(x) for _, x in res.history]}
    lb = res.lower_bound
    import dataclasses as _dc

    lb_dict = _dc.asdict(lb) if _dc.is_dataclass(lb) else lb
    extras = {"n_viewpoints_chosen": int(res.n_viewpoints), "lower_bound": clean_for_json(lb_dict),
              "length_lower_bound_m": float(res.length_lower_bound_m),
              "deterministic": bool(res.deterministic), "timings_s": clean_for_json(dict(res.timings_s)),
              "limits_hit": [str(x) for x in getattr(res, "limits_hit", ())],
              "move_evaluations": int(getattr(res, "move_evaluations", 0))}
    return OptimiserOutcome("cover_tour", np.asarray(res.path, np.int32), history,
                            bool(getattr(res, "interrupted", False)), extras)


def flown_direction_map(frame, cfg):  # type: ignore[no-untyped-def]
    """Local view direction -> the direction the firmware will fly (its stored gimbal angles), or None."""
    from exporters.profiles import get_profile

    prof = get_profile(cfg.firmware)

    def flown(dirs: np.ndarray) -> np.ndarray:
        yaw, pitch = frame.direction_to_yaw_pitch(dirs)
        p2, y2 = prof.flown_pose_angles(pitch, yaw, cfg)
        return frame.yaw_pitch_to_direction(np.asarray(y2, float), np.asarray(p2, float))

    return flown


def _sortie_entries(sp, frame, problem_path_len: int) -> list[dict[str, Any]]:  # type: ignore[no-untyped-def]
    out = []
    n = len(sp.sorties)
    for k, s in enumerate(sp.sorties):
        out.append({
            "index": k + 1, "of": n, "path_start": s.path_start, "path_end": s.path_end,
            "outbound_local_m": s.outbound_m, "return_local_m": s.return_m,
            "outbound_wgs84": frame.to_wgs84(s.outbound_m), "return_wgs84": frame.to_wgs84(s.return_m),
            "outbound_route_points": s.outbound_route_points, "return_route_points": s.return_route_points,
            "outbound_waypoints": int(len(s.outbound_m) - 2), "return_waypoints": int(len(s.return_m) - 2),
            "lengths_m": dict(s.lengths_m), "time_s": s.time_s, "battery_share": s.battery_share,
            "items": s.items, "photos": s.photos,
        })
    return out


def build_plan_dict(prep, outcome: OptimiserOutcome, frame, timings: dict[str, float], checker=None) -> dict[str, Any]:  # type: ignore[no-untyped-def]
    """Everything docs/outputs.md lists, local frame and WGS84, with the sorties."""
    from .coverage import coverage_by_points, coverage_by_poses
    from .poses import greedy_poses
    from .sorties import plan_sorties
    from .transit import TransitPlanner, transit_height_note

    site, problem, s = prep.site, prep.problem, prep.structure
    mcfg = site.mission
    checker = checker if checker is not None else _checker_for(prep)
    path = np.asarray(outcome.path, np.int32)
    t0 = time.perf_counter()
    poses = greedy_poses(problem, path, site.camera, direction_map=flown_direction_map(frame, mcfg))
    timings["poses"] = time.perf_counter() - t0
    pts = problem.points_m[path]
    cov, view_count = coverage_by_points(problem, path)
    cov_poses, pose_count = coverage_by_poses(problem, poses)
    yaw_north, pitch_geo = frame.direction_to_yaw_pitch(np.asarray(poses.direction, float)) if len(poses.node) else (np.zeros(0), np.zeros(0))
    wgs_path = frame.to_wgs84(pts) if len(pts) else np.zeros((0, 3))
    wgs_poses = frame.to_wgs84(np.asarray(poses.position_m, float)) if len(poses.node) else np.zeros((0, 3))
    pose_list = []
    for k in range(len(poses.node)):
        faces = poses.faces_of(k)
        pose_list.append({
            "path_index": int(poses.path_index[k]), "node": int(poses.node[k]),
            "local_m": poses.position_m[k], "wgs84": wgs_poses[k],
            "direction": poses.direction[k], "pitch_deg": float(poses.pitch_deg[k]),
            "yaw_local_deg": float(poses.yaw_local_deg[k]), "yaw_north_deg": float(yaw_north[k]),
            "faces": faces,
        })
    t0 = time.perf_counter()
    planner = TransitPlanner(problem, prep.space, checker, prep.takeoff_m, mcfg.transit_height_m,
                             zones=site.no_fly_zones)
    core = {"takeoff": {"local_m": prep.takeoff_m}, "path": {"local_m": pts}, "poses": pose_list}
    sp = plan_sorties(core, path, planner, frame, mcfg, checker=checker)
    timings["sorties"] = time.perf_counter() - t0
    for i, sortie in enumerate(sp.sorties):
        for pose in pose_list:
            if sortie.path_start <= pose["path_index"] <= sortie.path_end:
                pose["sortie"] = i + 1
    vis = prep.visibility
    achievable = float(vis.achievable_coverage)
    never = np.flatnonzero(vis.view_count == 0)
    lengths = {"inspection": polyline_length_m(pts),
               "inspected": float(sum(x.lengths_m["inspection"] for x in sp.sorties)),
               "outbound": float(sum(x.lengths_m["outbound"] for x in sp.sorties)),
               "return": float(sum(x.lengths_m["return"] for x in sp.sorties))}
    lengths["total"] = lengths["inspected"] + lengths["outbound"] + lengths["return"]
    takeoff_wgs = frame.to_wgs84(prep.takeoff_m[None, :])[0]
    anchor = frame.anchor
    notes = [n for n in (transit_height_note(planner),) if n]
    target = float(problem.coverage_target)
    short = []
    if cov < target - 1e-12:
        short.append(f"coverage {cov * 100:.2f} % by path points is below the target {target * 100:.2f} %")
    elif cov_poses < target - 1e-12:
        short.append(f"coverage {cov_poses * 100:.2f} % by the camera poses is below the target {target * 100:.2f} %")
    plan = {
        "format": FORMAT, "format_version": FORMAT_VERSION,
        "package_version": __import__("missionplan").__version__,
        "site_name": site.name,
        "site_file": str(site.source_path) if site.source_path else None,
        "interrupted": bool(outcome.interrupted),
        "complete": not short,
        "incomplete_reason": ("; ".join(short) + (" (the optimiser was interrupted)" if outcome.interrupted else "")
                              if short else None),
        "seed": int(site.seed),
        "method": outcome.method,
        "settings": site.to_dict(),
        "anchor": {"lat_deg": anchor.lat_deg, "lon_deg": anchor.lon_deg, "alt_amsl_m": anchor.alt_amsl_m,
                   "heading_deg": anchor.heading_deg},
        "takeoff": {"local_m": prep.takeoff_m, "lat_deg": takeoff_wgs[0], "lon_deg": takeoff_wgs[1],
                    "alt_amsl_m": takeoff_wgs[2]},
        "no_fly_zones": site.to_dict()["no_fly_zones"],
        "path": {"nodes": path, "local_m": pts, "wgs84": wgs_path},
        "sorties": _sortie_entries(sp, frame, len(path)),
        "poses": pose_list,
        "lengths_m": lengths,
        "coverage": {
            "target": site.coverage.target, "target_mode": site.coverage.mode,
            "target_absolute": problem.coverage_target,
            "achieved": cov, "achieved_by_poses": cov_poses, "achievable": achievable,
            "total_area_m2": s.total_area_m2,
            "never_visible_area_m2": float(s.face_area_m2[never].sum()),
            "unreachable_area_m2_by_reason": dict(vis.unreachable_area_m2_by_reason),
        },
        "faces": {"count": s.n_faces, "area_m2": s.face_area_m2, "weight": s.face_weight,
                  "view_count": view_count, "pose_count": pose_count, "never_visible": never},
        "history": outcome.history,
        "optimiser": outcome.extras,
        "timings_s": dict(timings),
        "summary": {"n_viewpoints": int(len(np.unique(path))), "n_path_points": int(len(path)),
                    "n_poses": int(len(pose_list)), "n_sorties": len(sp.sorties),
                    "estimated_flight_time_s": sp.total_time_s,
                    "mission_items": int(sum(x.items for x in sp.sorties)),
                    "battery_time_s": float(mcfg.battery_time_s), "battery_reserve": float(mcfg.battery_reserve),
                    "sortie_time_limit_s": float(sp.time_limit_s), "sortie_item_limit": int(sp.item_limit),
                    "notes": notes},
    }
    return clean_for_json(plan)


def predict_sorties(prep, frame) -> dict[str, Any]:  # type: ignore[no-untyped-def]
    """What `check` predicts for the sorties: a quick plain-greedy plan's poses, time, items and sortie split.

    The optimiser's path is usually shorter than the plain greedy tour (about
    0.7 x on the built-in bridge), so the real plan needs as many sorties or fewer.
    """
    from .solver.engine import plain_greedy_tour

    site = prep.site
    rng = np.random.default_rng(np.random.SeedSequence(site.seed).spawn(2)[0])
    res = plain_greedy_tour(prep.problem, rng)
    outcome = OptimiserOutcome("plain_greedy", np.asarray(res.path, np.int32), {}, False, {})
    plan = build_plan_dict(prep, outcome, frame, {}, checker=_checker_for(prep))
    sm = plan["summary"]
    return {"sorties": int(sm["n_sorties"]), "flight_time_s": float(sm["estimated_flight_time_s"]),
            "poses": int(sm["n_poses"]), "mission_items": int(sm["mission_items"]),
            "flown_length_m": float(plan["lengths_m"]["total"]),
            "sortie_time_limit_s": float(sm["sortie_time_limit_s"]), "sortie_item_limit": int(sm["sortie_item_limit"]),
            "basis": "a plain greedy cover + nearest-neighbour tour (the optimiser's plan is usually shorter)"}


def _frame_for(site):  # type: ignore[no-untyped-def]
    from geo import GeoAnchor, LocalFrame

    g = site.geo
    return LocalFrame.from_anchor(GeoAnchor(lat_deg=g.lat_deg, lon_deg=g.lon_deg, alt_amsl_m=g.alt_amsl_m,
                                            heading_deg=g.heading_deg))


def _checker_for(prep):  # type: ignore[no-untyped-def]
    from .safety import SafetyChecker

    return SafetyChecker.from_structure(prep.structure, prep.site.no_fly_zones, prep.site.grid.safety_distance_m)


def missions_for_plan(plan: dict[str, Any], site, checker, frame, firmware: str | None = None):  # type: ignore[no-untyped-def]
    """Build one mission per sortie of a plan and validate each; raise on any problem (nothing is written).

    A sortie over the (chosen) firmware's capacity is refused: the sorties were
    split for the settings the plan was made with.
    """
    import dataclasses

    from exporters.build import build_missions
    from exporters.validate import require_valid, validate_mission

    cfg = site.mission if firmware is None else dataclasses.replace(site.mission, firmware=firmware)
    missions = build_missions(plan, frame, cfg, checker=checker)
    takeoff = np.asarray(plan["takeoff"]["local_m"], float)
    reports = []
    for m in missions:
        rep = validate_mission(m, frame, checker, cfg, takeoff)
        require_valid(rep)
        reports.append(rep)
    return missions, reports, cfg


def mission_file_names(n_sorties: int, fmt: str, *, complete: bool = True) -> list[str]:
    """``mission_sortie1of3.plan`` ... one file per sortie (``mission_sortie1of1.plan`` for one);
    ``mission_sortie1of3_INCOMPLETE.plan`` ... for a plan below its coverage target."""
    ext = {"plan": "plan", "waypoints": "waypoints"}[fmt]
    tag = "" if complete else "_INCOMPLETE"
    return [f"mission_sortie{i + 1}of{n_sorties}{tag}.{ext}" for i in range(n_sorties)]


def run_plan(args: argparse.Namespace) -> int:
    site = _load_site(args, {
        "optimizer.method": getattr(args, "method", None), "coverage.target": getattr(args, "coverage", None),
        "optimizer.ga.population": getattr(args, "population", None),
        "optimizer.ga.generations": getattr(args, "generations", None),
        "optimizer.ga.ier": getattr(args, "ier", None), "optimizer.ga.ger": getattr(args, "ger", None),
        "optimizer.ga.tournament": getattr(args, "tournament", None),
        "mission.firmware": getattr(args, "firmware", None),
    })
    from .pipeline import prepare

    t_all = time.perf_counter()
    _check_output_dir(site.output_dir())
    frame = _frame_for(site)  # refuses an anchor off the globe before any work
    prep = prepare(site, progress=_stage_progress(args.quiet), refuse_unreachable=True)
    timings = dict(prep.clock.seconds)
    flag = _StopFlag()

    optimising = [True]

    def on_sigint(signum, frame_):  # type: ignore[no-untyped-def]
        if flag.stop:
            raise KeyboardInterrupt
        flag.stop = True
        if optimising[0]:
            sys.stderr.write("\nCtrl-C: stopping the optimiser, writing the best plan so far (Ctrl-C again to abort)\n")
        else:
            sys.stderr.write("\nCtrl-C: finishing the plan (Ctrl-C again to abort; the output folder then keeps "
                             "its earlier result)\n")

    # Ctrl-C once: the optimiser stops and the best plan so far is written. Ctrl-C again, any time
    # before the new folder is swapped in, aborts: the output folder is built beside the old one and
    # swapped in whole (missionplan.io.staged_folder), so it keeps its earlier result.
    old = signal.signal(signal.SIGINT, on_sigint)
    try:
        t0 = time.perf_counter()
        outcome = optimise(prep, quiet=args.quiet, should_stop=flag)
        optimising[0] = False
        timings["optimise"] = time.perf_counter() - t0
        plan = build_plan_dict(prep, outcome, frame, timings, checker=_checker_for(prep))
        return _finish_plan(args, site, prep, plan, frame, timings, t_all)
    finally:
        signal.signal(signal.SIGINT, old)


#: exit code of a plan that was written but is below its coverage target (interrupted, or the optimiser fell short)
EXIT_INCOMPLETE = 3


def _finish_plan(args, site, prep, plan, frame, timings, t_all) -> int:  # type: ignore[no-untyped-def]
    """Build and validate the missions, then write every output into a staged folder swapped in whole."""
    out_dir = site.output_dir()
    missions = mcfg = None
    if not args.no_export:
        checker = _checker_for(prep)
        missions, _, mcfg = missions_for_plan(plan, site, checker, frame)
        from exporters.validate import min_rtl_alt_m

        plan["summary"]["min_rtl_alt_m"] = float(min_rtl_alt_m(prep.structure.top_z_m, prep.takeoff_m))
    timings["total"] = time.perf_counter() - t_all
    plan["timings_s"] = clean_for_json(timings)
    # A Ctrl-C (the second one: the first only stops the optimiser) or any error while writing deletes the
    # staging folder: the output folder keeps its earlier complete result, or does not appear at all.
    with staged_folder(out_dir) as stage:
        _write_outputs(args, site, prep, plan, missions, stage)
        written = sorted(out_dir / p.name for p in stage.iterdir())
    _print_plan_summary(plan, written, mcfg)
    if not plan["complete"]:
        print(f"error: the plan is INCOMPLETE: {plan['incomplete_reason']}. Its mission files are marked "
              f"_INCOMPLETE; `missionplan export` and `upload` refuse it unless given --allow-incomplete",
              file=sys.stderr)
        return EXIT_INCOMPLETE
    return 0


def _write_outputs(args, site, prep, plan, missions, out_dir: Path) -> list[Path]:  # type: ignore[no-untyped-def]
    """Write plan.json, scene.npz, the mission files and the report into ``out_dir``."""
    s = prep.structure
    obst_v = np.asarray(s.obstacles.vertices, float) if s.obstacles is not None else np.zeros((0, 3))
    obst_f = np.asarray(s.obstacles.faces, np.int32) if s.obstacles is not None else np.zeros((0, 3), np.int32)
    scene = {"target_vertices_m": np.asarray(s.target.vertices, float),
             "target_faces": np.asarray(s.target.faces, np.int32), "obstacle_vertices_m": obst_v,
             "obstacle_faces": obst_f, "face_weight": np.asarray(s.face_weight, np.int32)}
    plan["scene_sha256"] = scene_digest(scene)
    written = [write_json_atomic(out_dir / "plan.json", plan)]
    written.append(write_npz_atomic(out_dir / "scene.npz", **scene))
    if missions is not None:
        written += _write_mission_files(missions, out_dir, site.output.formats, plan)
    if site.output.report and not args.no_report:
        written += _write_report(out_dir)
    return written


def _pitch_range(plan: dict[str, Any]) -> tuple[float | None, float | None]:
    pitches = [p["pitch_deg"] for p in plan["poses"]]
    return (max(pitches), min(pitches)) if pitches else (None, None)


def _check_output_dir(out_dir: Path) -> None:
    """Refuse, before any work, an output path that is an existing file (or lies under one), or a folder
    holding entries a staged rewrite could not carry over untouched (sub-folders, links)."""
    from .errors import ConfigError

    for p in (out_dir, *out_dir.parents):
        if p.exists():
            if not p.is_dir():
                raise ConfigError(f"output folder {out_dir}: {p} is an existing file, not a folder; "
                                  f"choose another --out")
            break
    odd = unkeepable_entries(out_dir)
    if odd:
        raise ConfigError(f"output folder {out_dir} holds {', '.join(odd[:5])}{' ...' if len(odd) > 5 else ''} "
                          "(a sub-folder or link the planner did not write): the folder is rewritten as a whole, so "
                          "choose another --out or move them out")


def _write_mission_files(missions, out_dir: Path, formats, plan) -> list[Path]:  # type: ignore[no-untyped-def]
    from exporters import export

    paths = []
    for fmt in formats:
        for m, name in zip(missions, mission_file_names(len(missions), fmt, complete=bool(plan.get("complete", True)))):
            paths.append(Path(export(m, out_dir / name, file_type=fmt)))
    return paths


def _write_report(out_dir: Path) -> list[Path]:
    from .report import write_plots, write_report

    pngs = write_plots(out_dir)
    html = write_report(out_dir)
    return [*pngs, html]


def _print_plan_summary(plan: dict[str, Any], written: list[Path], mcfg) -> None:  # type: ignore[no-untyped-def]
    c, L, sm = plan["coverage"], plan["lengths_m"], plan["summary"]
    rows = [
        ("site", plan["site_name"]),
        ("method", f"{plan['method']} (seed {plan['seed']})" + ("  INTERRUPTED: best so far" if plan["interrupted"] else "")),
        ("coverage achieved", f"{c['achieved'] * 100:.2f} % by path points, {c['achieved_by_poses'] * 100:.2f} % by poses"),
        ("coverage target", f"{c['target_absolute'] * 100:.2f} % absolute ({c['target_mode']} {c['target'] * 100:.1f} %)"),
        ("coverage achievable", f"{c['achievable'] * 100:.2f} %  (never visible: {c['never_visible_area_m2']:.2f} m2)"),
        ("inspection path", f"{L['inspection']:.1f} m"),
        ("total flown", f"{L['total']:.1f} m (inspected {L['inspected']:.1f} m, transits out {L['outbound']:.1f} m "
                        f"and back {L['return']:.1f} m)"),
        ("viewpoints / poses", f"{sm['n_viewpoints']} / {sm['n_poses']}"),
    ]
    rows.append(("estimated flight", f"{sm['estimated_flight_time_s'] / 60:.1f} min in {sm['n_sorties']} sortie(s) "
                                     f"({sm['mission_items']} mission items)"))
    rows.append(("battery", f"{sm['battery_time_s'] / 60:g} min, {sm['battery_reserve'] * 100:g} % reserve: at most "
                            f"{sm['sortie_time_limit_s'] / 60:.1f} min and {sm['sortie_item_limit']} items per sortie"))
    for so in plan["sorties"]:
        Ls = so["lengths_m"]
        rows.append((f"sortie {so['index']} of {so['of']}",
                     f"{so['time_s'] / 60:.1f} min ({so['battery_share'] * 100:.0f} % of a battery), {Ls['total']:.1f} m "
                     f"(transits {Ls['outbound']:.1f} + {Ls['return']:.1f} m), {so['items']} items, {so['photos']} photos"))
    if "min_rtl_alt_m" in sm:
        rows.append(("min RTL altitude", f"{sm['min_rtl_alt_m']:.1f} m above home (the mission itself never uses RTL)"))
    for note in sm.get("notes", []):
        rows.append(("note", note))
    opt = plan.get("optimiser") or {}
    if opt.get("deterministic") is False:
        rows.append(("note", "an opt-in wall-clock limit (optimizer.cover_tour.*time_limit_s) cut the optimiser: "
                             "this plan may differ on a faster or busier machine; unset it for a plan that depends "
                             "only on the input and the seed"))
    for k, v in plan["timings_s"].items():
        rows.append((f"time {k}", f"{v:.2f} s"))
    for p in written:
        rows.append(("written", str(p)))
    print(_fmt_table(rows))
    if mcfg is not None:
        from exporters.validate import summary_notes

        hi, lo = _pitch_range(plan)
        notes = summary_notes(mcfg, max_pitch_deg=hi, min_pitch_deg=lo, rtl_alt_m=plan["summary"].get("min_rtl_alt_m"))
        if notes:
            print("\nThe mission assumes these autopilot settings:")
            for n in notes:
                print(f"  - {n}")


def _site_from_plan(plan: dict[str, Any]):  # type: ignore[no-untyped-def]
    from .site import SiteConfig

    settings = dict(plan["settings"])
    base = Path(plan["site_file"]).parent if plan.get("site_file") else Path.cwd()
    try:
        return SiteConfig.from_dict(settings, base_dir=base, source_path=Path(plan["site_file"]) if plan.get("site_file") else None)
    except PlannerError as exc:
        raise PlanFileError(f"the settings stored in plan.json are not valid for this version: {exc}") from None


_SCENE_KEYS = ("target_vertices_m", "target_faces", "obstacle_vertices_m", "obstacle_faces", "face_weight")


def scene_digest(arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 of the scene arrays (names, dtypes, shapes, bytes), as plan.json records it."""
    import hashlib

    h = hashlib.sha256()
    for k in _SCENE_KEYS:
        a = np.ascontiguousarray(arrays[k])
        h.update(f"{k}:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _folder_checker(out_dir: Path, plan: dict[str, Any], site):  # type: ignore[no-untyped-def]
    """A safety checker over the geometry the plan was checked against (scene.npz), with the safety floor.

    The model file may have changed since, and plan.json may have been edited: the
    structure comes from scene.npz (which must be the one plan.json was written
    with) and the safety distance is never below :data:`grid.SAFETY_FLOOR_M`.
    """
    import trimesh

    from .grid import SAFETY_FLOOR_M
    from .safety import SafetyChecker
    from .structure import Structure

    path = out_dir / "scene.npz"
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: np.array(z[k]) for k in _SCENE_KEYS}
    except (OSError, KeyError, ValueError) as exc:
        raise PlanFileError(f"{path} is missing or unreadable ({exc}); re-run `missionplan plan`") from None
    if plan.get("scene_sha256") != scene_digest(arrays):
        raise PlanFileError(f"{path} is not the scene plan.json was planned and checked against (its digest "
                            "differs): the folder mixes two plans; re-run `missionplan plan`")
    target = trimesh.Trimesh(vertices=arrays["target_vertices_m"], faces=arrays["target_faces"], process=False)
    obstacles = (trimesh.Trimesh(vertices=arrays["obstacle_vertices_m"], faces=arrays["obstacle_faces"], process=False)
                 if len(arrays["obstacle_faces"]) else None)
    structure = Structure(target=target, obstacles=obstacles, face_weight=arrays["face_weight"])
    safety = max(float(site.grid.safety_distance_m), SAFETY_FLOOR_M)
    return SafetyChecker.from_structure(structure, site.no_fly_zones, safety)


def _refuse_incomplete(plan: dict[str, Any], allow: bool, what: str) -> None:
    if plan.get("complete", True) or allow:
        return
    from exporters.errors import ExportError

    raise ExportError(f"the plan is incomplete ({plan.get('incomplete_reason') or 'below its coverage target'}): "
                      f"refusing to {what} it; re-plan, or pass --allow-incomplete to {what} it anyway")


def cmd_export(args: argparse.Namespace) -> int:
    out_dir = Path(args.dir)
    plan = read_plan(out_dir)
    _refuse_incomplete(plan, args.allow_incomplete, "export")
    site = _site_from_plan(plan)
    frame = _frame_for(site)
    checker = _folder_checker(out_dir, plan, site)
    missions, _, mcfg = missions_for_plan(plan, site, checker, frame, firmware=args.firmware)
    formats = ("plan", "waypoints") if args.format == "all" else (args.format,)
    exts = tuple(f".{f}" for f in formats)
    # the folder is rebuilt whole: everything but the mission files of the formats written carries over
    with staged_folder(out_dir, keep=lambda name: not (name.startswith("mission") and name.endswith(exts))) as stage:
        _write_mission_files(missions, stage, formats, plan)
        paths = sorted(out_dir / p.name for p in stage.iterdir()
                       if p.name.startswith("mission") and p.name.endswith(exts))
    from exporters.validate import estimated_flight_time_s

    for p in paths:
        print(f"wrote {p}")
    times = [estimated_flight_time_s(m, mcfg) for m in missions]
    print(f"{sum(len(m) for m in missions)} items in {len(missions)} sortie(s) "
          f"({', '.join(f'{t / 60:.1f}' for t in times)} min), firmware {mcfg.firmware}, "
          f"estimated flight time {sum(times) / 60:.1f} min")
    return 0


def cmd_upload(args: argparse.Namespace) -> int:
    plan = read_plan(Path(args.dir))
    _refuse_incomplete(plan, args.allow_incomplete, "upload")
    site = _site_from_plan(plan)
    frame = _frame_for(site)
    checker = _folder_checker(Path(args.dir), plan, site)
    missions, _, mcfg = missions_for_plan(plan, site, checker, frame, firmware=args.firmware)
    if args.sortie is not None and not 1 <= args.sortie <= len(missions):
        from exporters.errors import ExportError

        raise ExportError(f"--sortie {args.sortie}: the plan has {len(missions)} sortie(s); give 1..{len(missions)}")
    if len(missions) > 1 and args.sortie is None and not args.dry_run:
        from exporters.errors import ExportError

        raise ExportError(f"the plan has {len(missions)} sorties (one battery each); upload one at a time, before "
                          f"each flight, with --sortie 1 .. --sortie {len(missions)}")
    mission = missions[(args.sortie or 1) - 1]
    if args.dry_run:
        print(f"dry run: {sum(len(m) for m in missions)} items in {len(missions)} sortie(s) for {mcfg.firmware} "
              f"validated; nothing was sent")
        return 0
    if not args.connect:
        from exporters.errors import ExportError

        raise ExportError("upload needs --connect URL (e.g. udpin://0.0.0.0:14550), or --dry-run to only validate")
    from exporters.mavsdk_upload import UploadError, upload_mission

    try:
        rep = upload_mission(mission, args.connect, timeout_s=args.timeout)
    except UploadError as exc:
        print(f"error: upload failed: {exc}", file=sys.stderr)
        return 2
    print(f"uploaded {rep.n_items} items to {args.connect}; read back and compared: "
          f"{'identical' if rep.verified else 'DIFFERENT'} ({rep.seconds:.1f} s)")
    return 0 if rep.verified else 2


def cmd_validate(args: argparse.Namespace) -> int:

    from exporters.readers import read_mission_file
    from exporters.validate import validate_mission

    from .pipeline import prepare_structure_only
    from .safety import SafetyChecker

    site = _load_site(args, {"mission.firmware": getattr(args, "firmware", None)})
    frame = _frame_for(site)
    structure = prepare_structure_only(site)
    checker = SafetyChecker.from_structure(structure, site.no_fly_zones, site.grid.safety_distance_m)
    mission = read_mission_file(Path(args.mission))
    from .pipeline import default_takeoff_m

    takeoff = np.asarray(site.takeoff.position_m, float) if site.takeoff.position_m else default_takeoff_m(structure)
    report = validate_mission(mission, frame, checker, site.mission, takeoff)
    if report.ok:
        print(f"{args.mission}: {len(mission)} items, no problem found")
        return 0
    # numbered as QGroundControl and the .waypoints file number them: home = 0, first item = 1
    print(f"{args.mission}: {len(report.problems)} problem(s) (items numbered as in the file, home = 0):")
    for index, reason in report.problems:
        print(f"  item {index + 1}: {reason}" if index >= 0 else f"  mission: {reason}")
    return 1


def cmd_view(args: argparse.Namespace) -> int:
    from .report.plots import PLOT_FILES

    out_dir = Path(args.dir)
    read_plan(out_dir)
    redrawn = {"report.html", *PLOT_FILES}
    with staged_folder(out_dir, keep=lambda name: name not in redrawn) as stage:
        paths = [out_dir / p.name for p in _write_report(stage)]
    for p in paths:
        print(f"wrote {p}")
    return 0


COMMANDS.update({"plan": run_plan, "export": cmd_export, "upload": cmd_upload, "validate": cmd_validate,
                 "view": cmd_view})
