"""Bad input on the ``missionplan`` command line: one ``error:`` line, exit code 2, nothing written.

Each case runs the installed console script in a subprocess with the working
directory in its own temporary folder. The contract checked every time
(:func:`e2e_util.assert_user_error`): no traceback, exit code 2 (``validate``:
1 when the mission has problems), exactly one stderr line (logged warnings
aside) that starts with ``error:`` and says what is wrong (the regexes of the
case); and (:func:`e2e_util.assert_unchanged`) no file added, removed or
modified in the output folder, where a user file placed beforehand must
survive untouched.

The cases are a table (``CASES``): each has a setup function that writes its
files into a fresh folder and returns the command line. A module fixture runs
every selected case concurrently (start-up of the interpreter, ~1 s of CPU,
dominates each run), then one test per case checks its result.
"""

from __future__ import annotations

import json
import re
import shutil
import socket
import struct
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest
import trimesh

from e2e_util import (
    FAST_PLAN_SETS,
    CliPool,
    Run,
    assert_unchanged,
    assert_user_error,
    cli_command,
    describe,
    frame_of_plan,
    load_plan,
    run_cli,
    snapshot,
    tiny_site,
    write_boxes_mesh,
)

USER_FILE = "my-notes.txt"


# ----------------------------------------------------------------------------------------------
# case table


@dataclass(frozen=True)
class Case:
    """One refused command.

    ``setup(folder) -> argv``: writes what the case needs into ``folder`` (the
    cwd of the run; ``folder / "out"`` already holds a user file) and returns
    the arguments after ``missionplan``. ``needs_plan``: ``folder`` is a copy of
    a planned tiny site (site.toml, tiny.obj, out/plan.json, out/mission.*).
    ``extra(run, folder, line)``: more assertions.
    """

    name: str
    setup: Callable[[Path], list[Any]]
    patterns: tuple[str, ...] = ()
    code: int = 2
    needs_plan: bool = False
    needs_site: bool = False
    xfail: str | None = None
    extra: Callable[[Run, Path, str], None] | None = None
    watch: str = "out"
    one_line: bool = True
    slow: bool = False


CASES: list[Case] = []


def case(name: str, *patterns: str, **kw: Any) -> Callable[[Callable[[Path], list[Any]]], Callable[[Path], list[Any]]]:
    def deco(fn: Callable[[Path], list[Any]]) -> Callable[[Path], list[Any]]:
        CASES.append(Case(name, fn, tuple(patterns), **kw))
        return fn

    return deco


def _site_with_mesh(d: Path, mesh_name: str, **model: object) -> Path:
    lines = [f'source = "{mesh_name}"'] + [f"{k} = {json.dumps(v)}" for k, v in model.items()]
    s = d / "s.toml"
    s.write_text("[model]\n" + "\n".join(lines) + "\n")
    return s


# -- the site file ------------------------------------------------------------------------------

case("site-missing", r"nosuch\.toml", r"does not exist|not found")(lambda d: ["check", "nosuch.toml", "-q"])


@case("site-is-a-folder", r"adir", r"folder|directory")
def _(d: Path) -> list[Any]:
    (d / "adir").mkdir()
    return ["check", "adir", "-q"]


for _name, _text in [("double-equals", b"this is = = not toml\n"), ("open-bracket", b"[grid\ninterval_m = 1\n"),
                     ("unterminated-string", b"name = 'unterminated\n"), ("binary", b"\x00\x01\x02binary\xff\xfe")]:
    def _mk(text: bytes) -> Callable[[Path], list[Any]]:
        def setup(d: Path) -> list[Any]:
            (d / "bad.toml").write_bytes(text)
            return ["check", "bad.toml", "-q"]
        return setup

    case(f"site-not-toml-{_name}", r"bad\.toml", r"TOML|cannot be read|UTF-8|decode")(_mk(_text))

for _toml, _wrong, _right in [
    ("[grid]\ninterval = 1.0\n", "grid.interval", "grid.interval_m"),
    ("[gird]\ninterval_m = 1.0\n", "gird", "grid"),
    ("[optimizer.ga]\npopulaton = 20\n", "optimizer.ga.populaton", "optimizer.ga.population"),
    ("[camera]\nfov = 90\n", "camera.fov", "camera.fov_deg"),
    ("[takeoff]\nposition = [0, 0, 0]\n", "takeoff.position", "takeoff.position_m"),
]:
    def _mk2(toml: str) -> Callable[[Path], list[Any]]:
        def setup(d: Path) -> list[Any]:
            (d / "s.toml").write_text(toml)
            return ["check", "s.toml", "-q"]
        return setup

    case(f"site-misspelt-{_wrong}", re.escape(f"'{_wrong}'"), re.escape(f"did you mean '{_right}'"))(_mk2(_toml))

case("set-misspelt-key", re.escape("'grid.intervall_m'"), re.escape("did you mean 'grid.interval_m'"),
     needs_site=True)(lambda d: ["plan", "site.toml", "--out", "out", "-q", "--set", "grid.intervall_m=1"])
case("set-without-equals", r"--set", r"TABLE\.KEY=VALUE|table\.key=value",
     needs_site=True)(lambda d: ["plan", "site.toml", "--out", "out", "-q", "--set", "grid.interval_m"])
case("set-string-for-number", r"grid\.interval_m", r"number",
     needs_site=True)(lambda d: ["plan", "site.toml", "--out", "out", "-q", "--set", "grid.interval_m=abc"])
case("set-nan", r"grid\.safety_distance_m", r"finite|range",
     needs_site=True)(lambda d: ["plan", "site.toml", "--out", "out", "-q", "--set", "grid.safety_distance_m=nan"])

# -- the mesh file ------------------------------------------------------------------------------


@case("mesh-missing", r"nope\.obj", r"does not exist")
def _(d: Path) -> list[Any]:
    return ["check", _site_with_mesh(d, "nope.obj"), "-q"]


def _garbage(kind: str) -> Callable[[Path], list[Any]]:
    def setup(d: Path) -> list[Any]:
        p = d / kind
        if kind == "text.stl":
            p.write_text("solid nonsense\n this is not a mesh at all\nendsolid\n")
        elif kind == "bad.ply":
            p.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 100\nproperty float x\nend_header\n"
                          + b"\x00" * 10)
        elif kind == "bad-index.obj":
            p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
        elif kind == "folder.obj":
            p.mkdir()
        elif kind == "points.xyz":
            p.write_text("0 0 0\n1 0 0\n")
        elif kind == "bad.glb":
            p.write_bytes(b"glTF\x02\x00\x00\x00" + b"\xff" * 40)
        elif kind == "random-bytes.obj":
            p.write_bytes(np.random.default_rng(0).bytes(3000))
        elif kind in ("truncated.stl", "header-claims-more.stl"):
            raw = trimesh.exchange.stl.export_stl(trimesh.creation.box(extents=[4, 2, 3]))
            p.write_bytes(raw[:84 + 50 * 5 + 20] if kind == "truncated.stl"
                          else raw[:80] + struct.pack("<I", 1000) + raw[84:])
        else:
            raise AssertionError(kind)
        return ["check", _site_with_mesh(d, kind), "-q"]

    return setup


def _no_module_blame(run: Run, d: Path, line: str) -> None:
    assert "No module named" not in line and "ModuleNotFoundError" not in line, \
        "the message blames a missing Python module instead of the file: " + line


for _kind in ["text.stl", "bad.ply", "bad-index.obj", "folder.obj", "points.xyz", "bad.glb"]:
    case(f"mesh-garbage-{_kind}", re.escape(_kind), extra=_no_module_blame)(_garbage(_kind))

# random bytes, a truncated binary STL, an STL whose header claims more triangles than it holds
# (these once said "ModuleNotFoundError: No module named 'charset_normalizer'")
for _kind in ["random-bytes.obj", "truncated.stl", "header-claims-more.stl"]:
    case(f"mesh-garbage-{_kind}", re.escape(_kind), extra=_no_module_blame)(_garbage(_kind))

for _name, _content in [("zero-bytes", ""), ("comment-only", "# nothing here\n"),
                        ("vertices-only", "v 0 0 0\nv 1 0 0\nv 0 1 0\n")]:
    def _mk3(content: str) -> Callable[[Path], list[Any]]:
        def setup(d: Path) -> list[Any]:
            (d / "e.obj").write_text(content)
            return ["check", _site_with_mesh(d, "e.obj"), "-q"]
        return setup

    case(f"mesh-empty-{_name}", r"e\.obj", r"no (triangle )?faces|empty")(_mk3(_content))


def _non_finite(bad: str, fmt: str) -> Callable[[Path], list[Any]]:
    def setup(d: Path) -> list[Any]:
        box = trimesh.creation.box(extents=[4, 2, 3])
        v = np.array(box.vertices)
        v[2, 1] = float(bad)
        name = f"m.{fmt}"
        if fmt == "obj":
            lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in v.tolist()]
            lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in box.faces.tolist()]
            (d / name).write_text("\n".join(lines) + "\n")
        else:
            with np.errstate(all="ignore"):
                trimesh.Trimesh(v, box.faces, process=False).export(str(d / name))
        return ["check", _site_with_mesh(d, name), "-q"]

    return setup


# (an STL with an infinite coordinate once printed numpy RuntimeWarnings before the error line)
for _bad in ["nan", "inf", "-inf"]:
    for _fmt in ["obj", "stl"]:
        case(f"mesh-{_bad}-vertex-{_fmt}", rf"m\.{_fmt}", r"NaN|infinite|finite")(_non_finite(_bad, _fmt))


def _absurd(extent_m: float, units: str) -> Callable[[Path], list[Any]]:
    def setup(d: Path) -> list[Any]:
        trimesh.creation.box(extents=[extent_m, extent_m * 0.35, extent_m * 0.2]).export(str(d / "bridge.obj"))
        return ["check", _site_with_mesh(d, "bridge.obj", units=units), "-q"]

    return setup


# a 25 m bridge exported in mm and declared metres is 25 km long
case("mesh-25km-bridge-in-m", r"bridge\.obj", r"extent", r"units", r'units = "mm"|millimetres')(_absurd(25_000.0, "m"))
case("mesh-2.5km-bridge-in-m", r"bridge\.obj", r"extent", r'units = "cm"|centimetres')(_absurd(2_530.0, "m"))
case("mesh-2.5cm-bridge-in-mm", r"bridge\.obj", r"extent", r'units = "m"|metres')(_absurd(25.3, "mm"))

# -- takeoff ------------------------------------------------------------------------------------

for _cmd in ["check", "plan"]:
    case(f"takeoff-inside-structure-{_cmd}", r"takeoff", r"inside", re.escape("[0.0, 0.0, 1.0]"), needs_site=True)(
        (lambda c: lambda d: [c, "site.toml", "-q", "--set", "takeoff.position_m=[0.0, 0.0, 1.0]"]
         + (["--out", "out"] if c == "plan" else []))(_cmd))

for _name, _zone in [
    ("box", '{type = "box", center_m = [-6.0, 0.0, 2.0], size_m = [2.0, 2.0, 4.0]}'),
    ("prism", '{type = "prism", polygon_m = [[-7.0, -1.0], [-5.0, -1.0], [-6.0, 1.0]], z_min_m = 0.0, z_max_m = 5.0}'),
]:
    case(f"takeoff-in-no-fly-{_name}", r"takeoff", r"no-fly zone", needs_site=True)(
        (lambda z: lambda d: ["plan", "site.toml", "--out", "out", "-q", "--set", f"no_fly_zones=[{z}]"])(_zone))

# -- settings out of range (command line) --------------------------------------------------------

for _name, _args, _pats in [
    ("population-0", ["--set", "optimizer.ga.population=0"], [r"optimizer\.ga\.population", r"\b0\b"]),
    ("population-negative", ["--set", "optimizer.ga.population=-5"], [r"optimizer\.ga\.population", r"-5"]),
    ("flag-population-0", ["--population", "0"], [r"population", r"\b0\b"]),
    ("ger-1.5", ["--set", "optimizer.ga.ger=1.5"], [r"optimizer\.ga\.ger", r"1\.5", r"\[0, 1\]"]),
    ("ger-negative", ["--set", "optimizer.ga.ger=-0.1"], [r"optimizer\.ga\.ger", r"-0\.1"]),
    ("flag-ger-2", ["--ger", "2"], [r"ger", r"\b2(\.0)?\b"]),
    ("tournament-above-population", ["--set", "optimizer.ga.population=20", "--set", "optimizer.ga.tournament=25"],
     [r"optimizer\.ga\.tournament", r"25", r"population"]),
    ("flag-tournament-above-population", ["--population", "10", "--tournament", "11"], [r"tournament", r"11"]),
    ("fov-0", ["--set", "camera.fov_deg=0"], [r"camera\.fov_deg", r"\b0(\.0)?\b", r"180"]),
    ("fov-181", ["--set", "camera.fov_deg=181"], [r"camera\.fov_deg", r"181"]),
    ("cover-tour-time-limit-0", ["--set", "optimizer.cover_tour.time_limit_s=0"],
     [r"optimizer\.cover_tour\.time_limit_s", r"\b0(\.0)?\b"]),
    ("lat-95", ["--set", "geo.lat_deg=95"], [r"geo\.lat_deg", r"95", r"globe|\[-90, 90\]"]),
    ("lon-minus-200", ["--set", "geo.lon_deg=-200"], [r"geo\.lon_deg", r"-200"]),
    ("method-unknown", ["--set", 'optimizer.method="annealing"'], [r"optimizer\.method", r"annealing"]),
    ("flag-coverage-1.5", ["--coverage", "1.5"], [r"coverage\.target", r"1\.5"]),
]:
    case(f"setting-{_name}", *_pats, needs_site=True)(
        (lambda a: lambda d: ["plan", "site.toml", "--out", "out", "-q", *a])(_args))

# -- the same, written in the site file ----------------------------------------------------------

for _name, _extra, _pats in [
    ("population-0", {"optimizer": {"ga": {"population": 0}}}, [r"optimizer\.ga\.population"]),
    ("ger-1.2", {"optimizer": {"ga": {"ger": 1.2}}}, [r"optimizer\.ga\.ger"]),
    ("fov-181", {"camera": {"fov_deg": 181.0}}, [r"camera\.fov_deg"]),
    ("lat-95", {"geo": {"lat_deg": 95.0}}, [r"geo\.lat_deg", r"95"]),
    ("time-limit-0", {"optimizer": {"cover_tour": {"time_limit_s": 0.0}}}, [r"optimizer\.cover_tour\.time_limit_s"]),
]:
    def _mk4(extra: dict[str, Any]) -> Callable[[Path], list[Any]]:
        def setup(d: Path) -> list[Any]:
            tiny_site(d, extra=extra)
            return ["plan", "site.toml", "--out", "out", "-q"]
        return setup

    case(f"site-file-{_name}", *_pats)(_mk4(_extra))


# -- grid and coverage --------------------------------------------------------------------------


def _site_100m(d: Path) -> Path:
    write_boxes_mesh(d / "long.obj", [((0.0, 0.0, 3.0), (100.0, 10.0, 6.0))])
    s = d / "s.toml"
    s.write_text('[model]\nsource = "long.obj"\n[takeoff]\nposition_m = [-60.0, 0.0, 0.0]\n')
    return s


_RSS_WRAPPER = (
    "import json, resource, subprocess, sys\n"
    "lim = json.loads(sys.argv[1])\n"
    "def pre():\n"
    "    if lim: resource.setrlimit(resource.RLIMIT_AS, (lim, lim))\n"
    "p = subprocess.run(json.loads(sys.argv[2]), capture_output=True, text=True, preexec_fn=pre, stdin=subprocess.DEVNULL)\n"
    "sys.stdout.write(p.stdout); sys.stderr.write(p.stderr)\n"
    "print('PEAK_RSS_KB', resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
    "sys.exit(p.returncode)\n"
)


def _child_peak_rss_mb(args: list[Any], cwd: Path, as_limit_bytes: int = 0) -> tuple[subprocess.CompletedProcess[str], float]:
    """Run the CLI from a fresh wrapper interpreter; its RUSAGE_CHILDREN peak RSS is the CLI's alone."""
    cmd = [*cli_command(), *map(str, args)]
    proc = subprocess.run([sys.executable, "-c", _RSS_WRAPPER, json.dumps(as_limit_bytes), json.dumps(cmd)],
                          cwd=str(cwd), capture_output=True, text=True, timeout=600, stdin=subprocess.DEVNULL)
    m = re.search(r"PEAK_RSS_KB (\d+)", proc.stdout)
    assert m, proc.stdout + proc.stderr
    proc.stdout = proc.stdout[:m.start()]
    return proc, int(m.group(1)) / 1024.0


case("grid-over-its-memory-budget", r"viewpoint grid would need about [\d,]+ MiB", r"grid\.memory_budget_mb allows 100 MiB",
     r"grid\.interval_m", needs_site=True)(
    lambda d: ["plan", "site.toml", "--out", "out", "-q", "--set", "grid.interval_m=0.05",
               "--set", "grid.memory_budget_mb=100"])


# -- output folder -------------------------------------------------------------------------------


@case("out-is-an-existing-file", r"afile", r"not a folder|is a file|exists|directory", needs_site=True, watch="afile")
def _(d: Path) -> list[Any]:
    (d / "afile").write_text("keep me\n")
    return ["plan", "site.toml", "--out", "afile", "-q", "--no-report", *FAST_PLAN_SETS]


case("setting-safety-distance-below-floor", r"grid\.safety_distance_m = 0", r"floor of 0\.5 m", needs_site=True)(
    lambda d: ["plan", "site.toml", "--out", "out", "-q", "--no-report", *FAST_PLAN_SETS,
               "--set", "grid.safety_distance_m=0"])
# the issue's own command: no site file, so the built-in bridge; refused before any work
case("builtin-bridge-safety-distance-0", r"grid\.safety_distance_m = 0", r"floor of 0\.5 m")(
    lambda d: ["plan", "--out", "out", "-q", "--set", "grid.safety_distance_m=0"])
case("validate-safety-distance-0.01", r"grid\.safety_distance_m = 0\.01", r"floor", needs_plan=True)(
    lambda d: ["validate", "out/mission_sortie1of1.waypoints", "site.toml", "--set", "grid.safety_distance_m=0.01"])
case("mission-split-removed", r"mission\.split", r"was removed", r"sorties", r"mission\.battery_time_s", needs_site=True)(
    lambda d: ["plan", "site.toml", "--out", "out", "-q", "--no-report", *FAST_PLAN_SETS, "--set", "mission.split=false"])
case("mission-battery-below-one-viewpoint", r"alone needs", r"battery", r"mission\.battery_time_s", needs_site=True)(
    lambda d: ["plan", "site.toml", "--out", "out", "-q", "--no-report", *FAST_PLAN_SETS,
               "--set", "mission.battery_time_s=20"])
case("mission-battery-reserve-100-percent", r"mission\.battery_reserve", r"\[0, 1\)", needs_site=True)(
    lambda d: ["plan", "site.toml", "--out", "out", "-q", "--no-report", *FAST_PLAN_SETS,
               "--set", "mission.battery_reserve=1.0"])
case("mission-transit-height-in-no-fly-zone", r"mission\.transit_height_m", r"no-fly zone", needs_site=True)(
    lambda d: ["plan", "site.toml", "--out", "out", "-q", "--no-report", *FAST_PLAN_SETS, "--set",
               'no_fly_zones=[{type = "box", center_m = [-6.0, 0.0, 6.0], size_m = [3.0, 3.0, 4.0]}]'])
case("mission-max-items-below-one-viewpoint", r"mission\.max_items", needs_site=True)(
    lambda d: ["plan", "site.toml", "--out", "out", "-q", "--no-report", *FAST_PLAN_SETS, "--set", "mission.max_items=10"])

# -- export / upload / validate / view / save-bridge --------------------------------------------

case("export-folder-without-plan-json", r"plan\.json", r"does not exist|missionplan plan")(
    lambda d: ["export", "out", "--format", "all"])
case("export-missing-folder", r"nowhere", r"does not exist")(lambda d: ["export", "nowhere", "--format", "all"])
case("view-folder-without-plan-json", r"plan\.json")(lambda d: ["view", "out"])


def _edit_plan(change: dict[str, Any]) -> Callable[[Path], list[Any]]:
    def setup(d: Path) -> list[Any]:
        plan = load_plan(d / "out")
        plan.update(change)
        (d / "out" / "plan.json").write_text(json.dumps(plan))
        return ["export", "out", "--format", "all"]

    return setup


case("export-format-version-99", r"format_version", r"\b99\b", needs_plan=True)(_edit_plan({"format_version": 99}))


@case("export-plan-json-safety-distance-0", r"grid\.safety_distance_m", r"floor", needs_plan=True)
def _(d: Path) -> list[Any]:
    plan = load_plan(d / "out")
    plan["settings"]["grid"]["safety_distance_m"] = 0.0      # an edited plan.json cannot lower the floor
    (d / "out" / "plan.json").write_text(json.dumps(plan))
    return ["export", "out", "--format", "all"]


@case("export-scene-npz-of-another-plan", r"scene\.npz", r"plan\.json", needs_plan=True)
def _(d: Path) -> list[Any]:
    with np.load(d / "out" / "scene.npz") as z:
        arrays = {k: np.array(z[k]) for k in z.files}
    arrays["target_vertices_m"][:, 2] += 0.5            # the structure moved: the missions were checked against another
    np.savez_compressed(d / "out" / "scene.npz", **arrays)
    return ["export", "out", "--format", "all"]


def _tamper_without_digest(command: list[str], digest: str) -> Callable[[Path], list[Any]]:
    """The issue's tampered folder: the structure in scene.npz moved 100 m, a path point (and its poses) moved
    into the block, and plan.json's scene digest deleted (``digest = "deleted"``) or set to null."""
    def setup(d: Path) -> list[Any]:
        with np.load(d / "out" / "scene.npz") as z:
            arrays = {k: np.array(z[k]) for k in z.files}
        arrays["target_vertices_m"][:, 0] += 100.0
        np.savez_compressed(d / "out" / "scene.npz", **arrays)
        k = len(load_plan(d / "out")["path"]["local_m"]) // 2
        _move_path_point_inside(d / "out", k, (0.0, 0.0, 1.5))     # centre of the 4 x 2 x 3 m block
        plan = load_plan(d / "out")
        if digest == "deleted":
            del plan["scene_sha256"]
        else:
            plan["scene_sha256"] = None
        (d / "out" / "plan.json").write_text(json.dumps(plan))
        return command

    return setup


# a plan.json without its scene digest cannot switch the scene check off: every reader refuses it
for _cmd, _argv in [("export", ["export", "out", "--format", "all"]), ("upload", ["upload", "out", "--dry-run"]),
                    ("view", ["view", "out", "-q"])]:
    for _digest in ["deleted", "null"]:
        case(f"{_cmd}-scene-digest-{_digest}-tampered-scene", r"scene_sha256", r"scene\.npz", r"cannot be checked",
             needs_plan=True)(_tamper_without_digest(_argv, _digest))


@case("export-incomplete-plan-refused", r"incomplete", r"--allow-incomplete", needs_plan=True)
def _(d: Path) -> list[Any]:
    plan = load_plan(d / "out")
    plan["complete"], plan["interrupted"] = False, True
    plan["incomplete_reason"] = "the optimiser was interrupted (Ctrl-C)"
    (d / "out" / "plan.json").write_text(json.dumps(plan))
    return ["export", "out", "--format", "all"]


case("upload-incomplete-plan-refused", r"incomplete", r"--allow-incomplete", needs_plan=True)(
    lambda d: (_edit_plan({"complete": False, "incomplete_reason": "coverage 56.00 % below 95.00 %"})(d)
               and ["upload", "out", "--dry-run"]))
case("export-format-version-0", r"format_version", needs_plan=True)(_edit_plan({"format_version": 0}))
case("export-other-format", r"format", needs_plan=True)(_edit_plan({"format": "something.else"}))


@case("export-plan-json-truncated", r"plan\.json", needs_plan=True)
def _(d: Path) -> list[Any]:
    (d / "out" / "plan.json").write_text('{"format": "missionplan.plan", "format_version": 1, ')
    return ["export", "out", "--format", "all"]


def _move_path_point_inside(plan_dir: Path, k: int, where_m: tuple[float, float, float]) -> None:
    """Hand-edit plan.json: path point k (local_m and the matching wgs84 entry, and its poses) moved to ``where_m``."""
    plan = load_plan(plan_dir)
    frame = frame_of_plan(plan)
    wgs = frame.to_wgs84(np.array([where_m], float))[0].tolist()
    plan["path"]["local_m"][k] = list(where_m)
    plan["path"]["wgs84"][k] = wgs
    for pose in plan["poses"]:
        if pose["path_index"] == k:
            pose["local_m"] = list(where_m)
            pose["wgs84"] = wgs
    (plan_dir / "plan.json").write_text(json.dumps(plan))


for _fw in ["ardupilot", "px4"]:
    def _mk5(fw: str) -> Callable[[Path], list[Any]]:
        def setup(d: Path) -> list[Any]:
            k = len(load_plan(d / "out")["path"]["local_m"]) // 2
            _move_path_point_inside(d / "out", k, (0.0, 0.0, 1.5))     # centre of the 4 x 2 x 3 m block
            return ["export", "out", "--format", "all", "--firmware", fw]
        return setup

    case(f"export-waypoint-inside-structure-{_fw}-writes-nothing", code=2, needs_plan=True, one_line=False)(_mk5(_fw))
    case(f"export-waypoint-inside-structure-{_fw}", r"item \d+", r"inside|clearance|safety|too close",
         needs_plan=True)(_mk5(_fw))


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _upload_time(run: Run, d: Path, line: str) -> None:
    # start-up and validation take a few seconds (more under load); the bound only catches a hang
    assert run.seconds < 3 + 60, f"took {run.seconds:.1f} s with --timeout 3 ({line})"


case("upload-no-vehicle", r"vehicle|autopilot|heartbeat", r"\b3(\.0)? ?s\b|second|time(d)? ?out|within",
     needs_plan=True, extra=_upload_time)(
    lambda d: ["upload", "out", "--connect", f"udpout://127.0.0.1:{_free_udp_port()}", "--timeout", "3"])
for _url in ["notaurl", "udp://", "udpout://127.0.0.1", "udpout://127.0.0.1:99999", "http://127.0.0.1:14550"]:
    case(f"upload-malformed-url-{_url}", r"url|connect|address|port", needs_plan=True, extra=_upload_time)(
        (lambda u: lambda d: ["upload", "out", "--connect", u, "--timeout", "3"])(_url))
case("upload-without-connect", r"--connect", needs_plan=True)(lambda d: ["upload", "out"])
# a timeout is bounded (1e9 s was accepted), and refused before the plan is even read
for _t in ["1e9", "0", "-3", "inf", "nan"]:
    case(f"upload-timeout-{_t}", r"--timeout = ", r"out of range", re.escape("(0, 3600]"), needs_plan=True,
         extra=_upload_time)((lambda t: lambda d: ["upload", "out", "--connect", "udpout://127.0.0.1:14550",
                                                   "--timeout", t])(_t))
case("upload-timeout-1e9-dry-run", r"--timeout = ", re.escape("(0, 3600]"))(
    lambda d: ["upload", "nowhere", "--dry-run", "--timeout", "1e9"])


def _edit_waypoints_item_inside(path: Path, frame: Any, where_m: tuple[float, float, float]) -> int:
    """Move the middle NAV_WAYPOINT of a .waypoints file to ``where_m``; return its seq (first column)."""
    lines = path.read_text().splitlines()
    home_amsl = float(lines[1].split("\t")[10])
    wps = [(i, ln.split("\t")) for i, ln in enumerate(lines) if i >= 2 and ln.split("\t")[3] == "16"]
    i, r = wps[len(wps) // 2]
    lat, lon, amsl = frame.to_wgs84(np.array([where_m], float))[0]
    alt = amsl - home_amsl if r[2] == "3" else amsl
    r[8], r[9], r[10] = f"{lat:.8f}", f"{lon:.8f}", f"{alt:.6f}"
    lines[i] = "\t".join(r)
    path.write_text("\n".join(lines) + "\n")
    return int(r[0])


@case("validate-waypoint-inside-structure", code=1, needs_plan=True, one_line=False)
def _validate_setup(d: Path) -> list[Any]:
    shutil.copy2(d / "out" / "mission_sortie1of1.waypoints", d / "edited.waypoints")
    seq = _edit_waypoints_item_inside(d / "edited.waypoints", frame_of_plan(load_plan(d / "out")), (0.0, 0.0, 1.5))
    (d / "edited-seq.txt").write_text(str(seq))
    return ["validate", "edited.waypoints", "site.toml"]


for _name, _content, _pats in [
    ("missing", None, [r"nope\.waypoints", r"No such file|does not exist|cannot read"]),
    ("no-header", "garbage\n", [r"QGC WPL 110"]),
    ("bad-number", "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tabc\t0\t0\t1\n", [r"line|row|number|abc"]),
]:
    def _mk6(content: str | None) -> Callable[[Path], list[Any]]:
        def setup(d: Path) -> list[Any]:
            if content is not None:
                (d / "nope.waypoints").write_text(content)
            return ["validate", "nope.waypoints", "site.toml"]
        return setup

    case(f"validate-unreadable-{_name}", *_pats, needs_site=True)(_mk6(_content))


def _quick(run: Run, d: Path, line: str) -> None:
    # refused before the geometry and before any setting is built (it once grew memory for minutes)
    assert run.seconds < 60, f"took {run.seconds:.1f} s ({line})"


case("sweep-a-million-seeds", r"x 1,000,000 seeds = 16,000,000 runs", r"max_runs = 10,000", r"CPU-hours",
     extra=_quick)(lambda d: ["sweep", "--seeds", "1000000", "--out", "out/sw", "-q"])


@case("sweep-grid-of-a-million-settings", r"1,000,000 settings", r"max_runs = 10,000", r"CPU-hours", extra=_quick)
def _(d: Path) -> list[Any]:
    levels = ", ".join(f"{0.1 * k:.1f}" for k in range(1, 11))
    (d / "big.toml").write_text(
        f'kind = "grid"\nseeds = 1\n[parameters]\nier = [{levels}]\nger = [{levels}]\nrule_based_share = [{levels}]\n'
        f'tournament = [{", ".join(str(k) for k in range(2, 12))}]\n'
        f'population = [{", ".join(str(k) for k in range(50, 550, 50))}]\n'
        f'coverage = [{", ".join(f"{0.5 + 0.05 * k:.2f}" for k in range(10))}]\n')
    return ["sweep", "--design", "big.toml", "--out", "out/sw", "-q"]


@case("save-bridge-existing-file", r"--overwrite")
def _(d: Path) -> list[Any]:
    (d / "out" / "b.obj").write_text("user data\n")
    return ["save-bridge", "out/b.obj", "-q"]


case("save-bridge-unknown-format", r"xyz", r"obj")(lambda d: ["save-bridge", "out/b.xyz", "-q"])
case("save-bridge-out-of-range", r"model\.bridge\.deck_width_m", r"-3")(
    lambda d: ["save-bridge", "out/b.obj", "--set", "deck_width_m=-3", "-q"])
case("save-bridge-misspelt", r"deck_widht_m")(lambda d: ["save-bridge", "out/b.obj", "--set", "deck_widht_m=10", "-q"])

CASE_BY_NAME = {c.name: c for c in CASES}
assert len(CASE_BY_NAME) == len(CASES), "duplicate case names"


# ----------------------------------------------------------------------------------------------
# running the table


def _copy_tree(src: Path, dst: Path) -> None:
    for p in src.iterdir():
        if p.is_dir():
            shutil.copytree(p, dst / p.name)
        else:
            shutil.copy2(p, dst / p.name)


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A planned tiny site (cover_tour, 5 s): site.toml, tiny.obj, out/ with plan.json and the mission files."""
    base = tmp_path_factory.mktemp("planned")
    tiny_site(base)
    proc = run_cli(["plan", "site.toml", "--out", "out", "-q", "--no-report", *FAST_PLAN_SETS], cwd=base)
    assert proc.returncode == 0, "the tiny plan failed" + describe(proc)
    return base


@pytest.fixture(scope="module")
def runs(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Set up and run every selected case concurrently; name -> Run (or the exception of its setup)."""
    selected = [it.callspec.params["name"] for it in request.session.items
                if getattr(it, "originalname", "") == "test_cli__user_error" and hasattr(it, "callspec")]
    pool = CliPool(workers=3)
    out: dict[str, Any] = {}
    plan_base: Path | None = None

    def start(c: Case) -> None:
        nonlocal plan_base
        d = tmp_path_factory.mktemp(re.sub(r"[^A-Za-z0-9_-]", "_", c.name)[:40])
        try:
            if c.needs_plan:
                if plan_base is None:
                    plan_base = request.getfixturevalue("planned")
                _copy_tree(plan_base, d)
                plan = load_plan(d / "out")
                plan["site_file"] = str(d / "site.toml")
                (d / "out" / "plan.json").write_text(json.dumps(plan))
            elif c.needs_site:
                tiny_site(d)
            (d / "out").mkdir(exist_ok=True)
            (d / "out" / USER_FILE).write_text("the user's own file; must survive\n")
            args = c.setup(d)
        except Exception as exc:  # reported by the case's test
            out[c.name] = exc
            return
        pool.submit(c.name, args, cwd=d, folder=d / c.watch)

    try:
        for c in CASES:
            if c.name in selected and not c.needs_plan:
                start(c)
        for c in CASES:
            if c.name in selected and c.needs_plan:
                start(c)
        for name in selected:
            if name not in out:
                out[name] = pool.get(name)
    finally:
        pool.close()
    return out


#: the first variant of each case of the brief runs by default; the other variants are marked slow.
DEFAULT_CASES = {
    "site-missing", "site-not-toml-double-equals", "site-misspelt-grid.interval", "site-misspelt-gird",
    "mesh-missing", "mesh-garbage-text.stl", "mesh-garbage-random-bytes.obj", "mesh-garbage-truncated.stl",
    "mesh-empty-zero-bytes", "mesh-nan-vertex-obj", "mesh-inf-vertex-stl", "mesh-25km-bridge-in-m",
    "takeoff-inside-structure-plan", "takeoff-in-no-fly-box",
    "setting-population-0", "setting-population-negative", "setting-ger-1.5", "setting-ger-negative",
    "setting-tournament-above-population", "setting-fov-0", "setting-fov-181", "setting-cover-tour-time-limit-0",
    "setting-lat-95", "out-is-an-existing-file", "mission-split-removed", "mission-battery-below-one-viewpoint",
    "mission-battery-reserve-100-percent", "mission-transit-height-in-no-fly-zone",
    "setting-safety-distance-below-floor", "validate-safety-distance-0.01", "export-plan-json-safety-distance-0",
    "export-scene-npz-of-another-plan", "export-incomplete-plan-refused", "upload-incomplete-plan-refused",
    "mission-max-items-below-one-viewpoint", "export-folder-without-plan-json", "export-format-version-99",
    "export-waypoint-inside-structure-ardupilot", "export-waypoint-inside-structure-ardupilot-writes-nothing",
    "upload-no-vehicle", "upload-malformed-url-notaurl", "validate-waypoint-inside-structure",
    "save-bridge-existing-file", "builtin-bridge-safety-distance-0",
    "export-scene-digest-deleted-tampered-scene", "upload-scene-digest-null-tampered-scene",
    "view-scene-digest-deleted-tampered-scene", "sweep-a-million-seeds", "sweep-grid-of-a-million-settings",
    "grid-over-its-memory-budget", "upload-timeout-1e9", "upload-timeout-1e9-dry-run",
}
assert DEFAULT_CASES <= set(CASE_BY_NAME), sorted(DEFAULT_CASES - set(CASE_BY_NAME))


def _param(c: Case) -> Any:
    marks = [pytest.mark.xfail(strict=True, reason=c.xfail)] if c.xfail else []
    if c.name not in DEFAULT_CASES:
        marks.append(pytest.mark.slow)
    return pytest.param(c.name, id=c.name, marks=marks)


@pytest.mark.parametrize("name", [_param(c) for c in CASES])
def test_cli__user_error(name: str, runs: dict[str, Any]) -> None:
    c = CASE_BY_NAME[name]
    run = runs[name]
    if isinstance(run, Exception):
        raise run
    if c.one_line:
        line = assert_user_error(run.proc, *c.patterns, code=c.code)
    else:
        info = describe(run.proc)
        assert "Traceback" not in run.proc.stderr, info
        assert run.proc.returncode == c.code, info
        line = run.proc.stdout
    assert_unchanged(run.before, run.folder)
    assert (run.cwd / "out" / USER_FILE).read_text() == "the user's own file; must survive\n"
    if c.watch == "out":
        assert not (run.cwd / "out" / "plan.json").exists() or c.needs_plan, "plan.json written by a refused command"
    if c.extra is not None:
        c.extra(run, run.cwd, line)
    if c.name == "validate-waypoint-inside-structure":
        seq = int((run.cwd / "edited-seq.txt").read_text())
        found = dict((int(a), b) for a, b in re.findall(r"item (\d+): (.*)", run.proc.stdout))
        info = describe(run.proc)
        assert found, "no 'item N: reason' line" + info
        assert seq in found, f"the edited item (seq {seq} in the file) is not named" + info
        assert re.search(r"inside|clearance|safety|too close", found[seq], re.IGNORECASE), info


# ----------------------------------------------------------------------------------------------
# cases with their own measurements


def test_grid__too_fine_is_refused_before_allocating(tmp_path: Path) -> None:
    s = _site_100m(tmp_path)
    (tmp_path / "out").mkdir()
    before = snapshot(tmp_path / "out")
    proc, peak_mb = _child_peak_rss_mb(["plan", s, "--out", "out", "-q", "--set", "grid.interval_m=0.001"], tmp_path)
    line = assert_user_error(proc, r"grid\.interval_m", r"grid\.max_points|points")
    assert_unchanged(before, tmp_path / "out")
    # the planner's imports alone are ~190 MB (numba, trimesh, scipy); a 1.4e13-point grid would be terabytes
    assert peak_mb < 600, f"child peak RSS {peak_mb:.0f} MB: the grid was allocated before the refusal ({line})"


def test_grid__too_fine_for_the_visibility_stage_is_refused_before_the_grid(tmp_path: Path) -> None:
    # the case: the built-in bridge at 0.1 m. Its grid fits its own budget (8 GiB of working memory,
    # allowed here), but the visibility matrix it implies (17 GB) does not fit the 8,000 MiB given: refused by
    # the forecast, before the grid is built (it once peaked at 7.2 GB and ran 100 s before the visibility refusal)
    (tmp_path / "out").mkdir()
    before = snapshot(tmp_path / "out")
    t0 = time.monotonic()
    proc, peak_mb = _child_peak_rss_mb(["check", "-q", "--out", "out", "--set", "grid.interval_m=0.1",
                                        "--set", "grid.memory_budget_mb=16000",
                                        "--set", "visibility.memory_budget_mb=8000"], tmp_path)
    line = assert_user_error(proc, r"visibility stage would need about [\d,]+ MiB", r"a forecast of",
                             r"visibility\.memory_budget_mb allows 8,000 MiB", r"raise grid\.interval_m",
                             r"before the grid is built")
    assert_unchanged(before, tmp_path / "out")
    assert peak_mb < 600, f"child peak RSS {peak_mb:.0f} MB: the grid was allocated before the refusal ({line})"
    assert time.monotonic() - t0 < 120


@pytest.mark.slow
def test_grid__raised_max_points_still_refused_before_allocating(tmp_path: Path) -> None:
    s = _site_100m(tmp_path)
    proc, peak_mb = _child_peak_rss_mb(
        ["check", s, "-q", "--set", "grid.interval_m=0.04", "--set", "grid.max_points=2000000000"], tmp_path,
        as_limit_bytes=4 << 30)
    assert_user_error(proc, r"grid\.interval_m")
    assert peak_mb < 600, f"child peak RSS {peak_mb:.0f} MB before the refusal"


def test_coverage__unreachable_absolute_target_states_the_maximum(tmp_path: Path) -> None:
    site = tiny_site(tmp_path)
    chk = run_cli(["check", site, "-q", "--out", "chk"], cwd=tmp_path)
    assert chk.returncode == 0, describe(chk)
    achievable = json.loads((tmp_path / "chk" / "check.json").read_text())["achievable_coverage"]
    assert 0.5 < achievable < 0.99
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / USER_FILE).write_text("x\n")
    before = snapshot(tmp_path / "out")
    # a GA that would run for hours if it started: the refusal must come before optimising
    t0 = time.monotonic()
    proc = run_cli(["plan", site, "--out", "out", "-q", "--method", "ga", "--set", "coverage.target=0.995",
                    "--set", "optimizer.ga.generations=1000000", "--set", "optimizer.ga.population=500"], cwd=tmp_path)
    elapsed = time.monotonic() - t0
    line = assert_user_error(proc, r"coverage\.target", r"cannot be reached|unreachable|above")
    assert_unchanged(before, tmp_path / "out")
    assert elapsed < 60, f"the refusal came after {elapsed:.0f} s: after optimising?"
    shares = [float(x) / 100 for x in re.findall(r"(\d+(?:\.\d+)?)\s*%", line)]
    fracs = [float(x) for x in re.findall(r"(?<![\d.])(0\.\d+)(?![\d%])", line)]
    assert any(abs(x - achievable) < 1e-4 for x in shares + fracs), \
        f"the message does not state the achievable maximum {achievable:.4f}: {line}"


def test_plan__fly_through_with_an_exposure_no_photo_can_meet_is_refused_and_writes_nothing(tmp_path: Path) -> None:
    proc = run_cli(["plan", "--out", "out", "-q", "--no-report", *FAST_PLAN_SETS,
                    "--set", 'mission.capture="fly_through"', "--set", "camera.exposure_s=0.5"], cwd=tmp_path)
    assert_user_error(proc, r"camera\.exposure_s = 0\.5 s", r"no photo can be taken in motion",
                      r"mission\.capture = 'stop'")
    assert not (tmp_path / "out").exists()
