"""Safety invariants of planned missions, checked with independent brute-force float64 geometry.

DESIGN.md, "Safety invariants": no path point, and no point on any straight leg
between consecutive mission positions (takeoff and return legs too), is closer
than ``grid.safety_distance_m`` to any mesh or inside a no-fly zone; the
mission starts with a takeoff at the takeoff point and ends with a landing
there, never RTL.

How it is checked here (tests/e2e_util.py; nothing of missionplan's geometry
engine is used):

* the TRUTH is the input geometry, not the planner's processed copy: the boxes
  this file generates (or the example's mesh file with the site file's
  transform applied by this file, or the built-in bridge's generator output),
  plus the ground as the infinite plane ``z = ground_z_m``;
* exact point-triangle and segment-triangle distances over ALL triangles
  (bounding-sphere pruning only skips triangles whose exact lower bound
  already clears the threshold; no sampling);
* no-fly zones: exact segment-vs-yawed-box (slab clipping) and
  segment-vs-prism (z clip, then 2-D polygon containment / edge crossing);
* "inside a closed mesh": exact box containment for generated boxes,
  ray-parity (three random rays, majority) over the watertight parts of a
  mesh file;
* what is checked: every sortie's share of the plan.json path and its transit
  points; every leg between consecutive points; every leg of each sortie's
  mission as the vehicle flies it, read back from mission_sortieKofN.waypoints with pymavlink's
  MAVWPLoader and converted to the local frame with geo.LocalFrame (home ->
  top of the vertical takeoff climb -> each waypoint -> above the landing
  point -> vertical descent to the ground).
* EXEMPTION, exactly: on the two vertical legs at the takeoff point (the
  takeoff climb and the landing descent), clearance to the GROUND PLANE is
  not required (the vehicle stands on it). Their clearance to every other
  mesh and the no-fly zones are checked over the whole leg. Both legs must be
  vertical (horizontal offset < 1 cm), or the exemption does not apply.
* tolerance: none. Positions read back from mission.waypoints carry the file's
  quantisation (8 decimals of a degree, ~1.1 mm; altitude 1 um) and the
  vehicle stores them coarser still (1e-7 deg, whole centimetres); the planner
  keeps a 3 cm margin (missionplan.space.grid.PLANNING_MARGIN_M) so that the flown
  positions keep the full safety distance.
"""

from __future__ import annotations

from paths import EXAMPLES

import json
import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pytest

from e2e_util import (
    FAST_PLAN_SETS,
    CliPool,
    Triangles,
    Truth,
    box_mesh,
    box_triangles,
    check_flown_mission,
    closed_components,
    describe,
    frame_of_plan,
    load_plan,
    to_toml,
    truth_of_boxes,
    violations_legs,
    violations_points,
)

#: the smallest grid.safety_distance_m the planner accepts (missionplan.space.grid.SAFETY_FLOOR_M, a user-facing rule)
SAFETY_FLOOR_M = 0.5


# ----------------------------------------------------------------------------------------------
# one output folder


def check_output_folder(out: Path, truth: Truth) -> list[str]:
    """Every safety violation of a planned output folder (empty list = safe)."""
    plan = load_plan(out)
    bad: list[str] = []
    path = np.asarray(plan["path"]["local_m"], float)
    launches = [np.asarray(lp["local_m"], float) for lp in plan.get("launch_points") or [plan["takeoff"]]]
    assert len(path) >= 1
    # plan.json: points and legs of every sortie's share and transits (the first outbound leg and
    # the last return leg are the vertical ones at the takeoff point)
    sorties = plan["sorties"]
    if not sorties:
        bad.append("plan.json has no sorties")
    for so in sorties:
        k, a, b = so["index"], so["path_start"], so["path_end"]
        takeoff = launches[int(so.get("launch", 0))]        # the sortie's own launch point
        share = path[a:b + 1]
        bad += violations_points(truth, share, f"sortie {k} path point")
        bad += violations_legs(truth, share[:-1], share[1:], f"sortie {k} path leg")
        outbound = np.asarray(so["outbound_local_m"], float)
        ret = np.asarray(so["return_local_m"], float)
        bad += violations_points(truth, outbound[1:], f"sortie {k} outbound point")
        bad += violations_points(truth, ret[:-1], f"sortie {k} return point")
        for name, poly, vert in ((f"sortie {k} outbound leg", outbound, 0), (f"sortie {k} return leg", ret, len(ret) - 2)):
            if len(poly) >= 2:
                v = poly[vert + 1] - poly[vert]
                if np.hypot(v[0], v[1]) > 0.01:
                    bad.append(f"{name} {vert} at the takeoff point is not vertical: {poly[vert].tolist()} -> "
                               f"{poly[vert + 1].tolist()}")
                bad += violations_legs(truth, poly[:-1], poly[1:], name, ground_exempt=[vert])
        if np.linalg.norm(outbound[0] - takeoff) > 1e-6 or np.linalg.norm(ret[-1] - takeoff) > 1e-6:
            bad.append(f"sortie {k}: transit does not start / end at the takeoff point {takeoff.tolist()}")
        if np.linalg.norm(outbound[-1] - path[a]) > 1e-6 or np.linalg.norm(ret[0] - path[b]) > 1e-6:
            bad.append(f"sortie {k}: transit does not join its share of the inspection path")

    # the missions as flown, one file per sortie
    files = sorted(out.glob("mission_sortie*of*.waypoints"),
                   key=lambda p: int(p.name[len("mission_sortie"):].split("of")[0]))
    if len(files) != len(sorties):
        bad.append(f"{len(files)} mission_sortieKofN.waypoints files for {len(sorties)} sorties")
        return bad
    pose_pts = sorted({q["path_index"] for q in plan["poses"]})
    for wp, so in zip(files, sorties):
        share = path[so["path_start"]:so["path_end"] + 1]
        # the flight passes through every point of its share (merged points lie on the merged legs; with
        # pointing 'approach' every pose-bearing point: check_flown_mission)
        bad += [f"{wp.name}: {m}" for m in check_flown_mission(wp, plan, truth, path_m=share,
                                                                 takeoff_m=launches[int(so.get("launch", 0))])]
    flown = [i for i in pose_pts for so in sorties if so["path_start"] <= i <= so["path_end"]]
    if flown != pose_pts:
        bad.append("not every viewpoint with a pose is flown by exactly one sortie")
    return bad


# ----------------------------------------------------------------------------------------------
# random scenes


@dataclass
class RandomScene:
    seed: int
    target_boxes: list[tuple[Any, ...]]        # (center, size, yaw_deg, pitch_deg)
    obstacle_boxes: list[tuple[Any, ...]]
    zones: list[dict[str, Any]]
    takeoff_m: tuple[float, float, float]
    method: str = "cover_tour"

    safety_m: float = 0.5
    open_parts: list[np.ndarray] = field(default_factory=list)   # (k, 3, 3) triangle soups: thin plates, open boxes
    more_takeoffs_m: list[tuple[float, float, float]] = field(default_factory=list)   # further launch points

    @classmethod
    def generate(cls, seed: int, method: str = "cover_tour") -> "RandomScene":
        """3-6 boxes of random sizes on the ground (some overlap, half of them yawed), a floating deck slab
        (tilted up to 8 deg), sometimes a tilted beam and a pole obstacle, in half the scenes a thin plate
        and in half an open-topped box (open meshes), random no-fly boxes (yawed) and
        prisms, a random safety distance in [0.5, 1.0] m (the floor, 0.5 m, in every third scene); takeoff on the
        ground outside."""
        rng = np.random.default_rng(seed)
        boxes: list[tuple[Any, ...]] = []
        for _ in range(int(rng.integers(3, 7))):
            sx, sy = rng.uniform(0.8, 3.5, 2)
            sz = rng.uniform(1.0, 4.5)
            cx, cy = rng.uniform(-5, 5), rng.uniform(-2.0, 2.0)
            yaw = float(rng.uniform(0, 90)) if rng.random() < 0.5 else 0.0
            boxes.append(((float(cx), float(cy), float(sz / 2)), (float(sx), float(sy), float(sz)), yaw, 0.0))
        L, W, T = rng.uniform(8, 13), rng.uniform(2.5, 4.5), rng.uniform(0.3, 0.6)
        zc = rng.uniform(4.0, 5.5)
        boxes.append(((float(rng.uniform(-1, 1)), float(rng.uniform(-0.5, 0.5)), float(zc)), (float(L), float(W), float(T)),
                      float(rng.uniform(-10, 10)), float(rng.uniform(-8, 8))))
        if rng.random() < 0.5:      # a tilted beam under the deck
            boxes.append(((float(rng.uniform(-3, 3)), float(rng.uniform(-1, 1)), float(zc - 1.5)), (5.0, 0.5, 0.5),
                          float(rng.uniform(0, 180)), float(rng.uniform(15, 35))))
        corners = np.concatenate([np.asarray(box_mesh(b).vertices) for b in boxes])
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        obstacles: list[tuple[Any, ...]] = []
        if rng.random() < 0.6:      # a pole beside the structure
            side = 1 if rng.random() < 0.5 else -1
            obstacles.append(((float(rng.uniform(-3, 3)), float(side * (hi[1] + rng.uniform(1.0, 2.0))), 2.5),
                              (0.4, 0.4, 5.0), float(rng.uniform(0, 90)), 0.0))
        zones: list[dict[str, Any]] = []
        side = 1 if rng.random() < 0.5 else -1
        zones.append({"type": "box", "center_m": [float(rng.uniform(-3, 4)), float(side * (hi[1] + rng.uniform(1.0, 2.5))),
                                                   float(rng.uniform(1.5, 4.0))],
                      "size_m": [float(rng.uniform(1.5, 3.0)), float(rng.uniform(1.0, 2.0)), float(rng.uniform(2.0, 4.0))],
                      "yaw_deg": float(rng.uniform(0, 90))})
        if rng.random() < 0.7:
            x0 = float(hi[0] + rng.uniform(0.5, 2.0))
            y0 = float(rng.uniform(-2, 2))
            n = int(rng.integers(3, 7))
            ang = np.sort(rng.uniform(0, 2 * np.pi, n))
            r = rng.uniform(0.8, 1.8, n)
            poly = [[x0 + 1.8 + float(ri * np.cos(a)), y0 + float(ri * np.sin(a))] for a, ri in zip(ang, r)]
            zones.append({"type": "prism", "polygon_m": poly, "z_min_m": 0.0, "z_max_m": float(rng.uniform(3.0, 8.0))})
        takeoff = (float(lo[0] - rng.uniform(3.5, 5.0)), float(rng.uniform(-2, 2)), 0.0)
        # every third scene at the smallest safety distance the planner accepts (the floor)
        safety = float(rng.uniform(SAFETY_FLOOR_M, 1.0))
        scene = cls(seed, boxes, obstacles, zones, takeoff, method, SAFETY_FLOOR_M if seed % 3 == 0 else safety,
                    _open_parts(np.random.default_rng([seed, 7]), lo, hi))
        # in half the scenes a second launch point past the far end, outside every zone (moves between them free,
        # a small battery: several sorties)
        r2 = np.random.default_rng([seed, 11])
        if r2.random() < 0.5:
            from missionplan.space.zones import points_in_zones, zone_from_dict

            p2 = (float(hi[0] + r2.uniform(3.0, 6.0)), float(r2.uniform(-6, 6)), 0.0)
            zs = [zone_from_dict(z, "zone") for z in zones]
            if not zs or not bool(points_in_zones(zs, np.array([p2]))[0]):
                scene.more_takeoffs_m = [p2]
        return scene

    def write(self, folder: Path) -> Path:
        from e2e_util import write_boxes_mesh

        import trimesh

        folder.mkdir(parents=True, exist_ok=True)
        write_boxes_mesh(folder / "target.obj", self.target_boxes)
        if self.open_parts:          # thin plates and open boxes: one mesh file with the boxes
            parts = [trimesh.load(str(folder / "target.obj"), process=False, force="mesh")]
            parts += [trimesh.Trimesh(vertices=t.reshape(-1, 3), faces=np.arange(t.size // 3).reshape(-1, 3),
                                      process=False) for t in self.open_parts]
            trimesh.util.concatenate(parts).export(str(folder / "target.obj"))
        data: dict[str, Any] = {
            "name": f"random scene {self.seed}",
            "seed": self.seed,
            "model": {"source": "target.obj", "remesh_max_edge_m": 0.8, "segments": 2},
            "takeoff": ([{"position_m": list(p)} for p in [self.takeoff_m, *self.more_takeoffs_m]]
                        if self.more_takeoffs_m else {"position_m": list(self.takeoff_m)}),
            "grid": {"interval_m": 1.0, "safety_distance_m": self.safety_m},
            "coverage": {"target": 0.6, "mode": "relative"},
            "optimizer": {"method": self.method},
            "no_fly_zones": self.zones,
        }
        if self.more_takeoffs_m:
            # several short sorties, free moves: the split has reasons to fly some from the second point
            data["mission"] = {"relocation_s": 0.0, "battery_time_s": 150.0}
        if self.obstacle_boxes:
            write_boxes_mesh(folder / "pole.stl", self.obstacle_boxes)
            data["obstacles"] = [{"source": "pole.stl"}]
        (folder / "site.toml").write_text(to_toml(data))
        return folder / "site.toml"

    def truth(self) -> Truth:
        t = truth_of_boxes(f"random-{self.seed}", self.target_boxes + self.obstacle_boxes, self.zones,
                           safety_m=self.safety_m)
        if self.open_parts:          # open parts are surfaces, not solids: clearance only
            t.meshes = t.meshes.concat(Triangles.of(np.concatenate(self.open_parts)))
        return t


def _rect(center: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Two triangles of the rectangle centre +- u +- v (u, v: half-edge vectors)."""
    c = np.asarray(center, float)
    p = [c - u - v, c + u - v, c + u + v, c - u + v]
    return np.array([[p[0], p[1], p[2]], [p[0], p[2], p[3]]])


def _open_parts(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray) -> list[np.ndarray]:
    """Half the scenes get a thin plate (a zero-thickness sign or fin, tilted), half an open-topped box beside
    the structure: open meshes, whose inside no ray test can decide, only their surfaces."""
    parts: list[np.ndarray] = []
    side = 1.0 if rng.random() < 0.5 else -1.0
    if rng.random() < 0.5:
        a = math.radians(float(rng.uniform(0, 180)))
        tilt = math.radians(float(rng.uniform(-30, 30)))
        u = np.array([math.cos(a), math.sin(a), 0.0]) * float(rng.uniform(1.0, 2.0))
        v = np.array([-math.sin(a) * math.sin(tilt), math.cos(a) * math.sin(tilt), math.cos(tilt)]) * float(rng.uniform(0.8, 1.5))
        c = np.array([float(rng.uniform(lo[0], hi[0])), float(side * (hi[1] + rng.uniform(2.0, 3.5))),
                      float(abs(v[2]) + rng.uniform(0.3, 1.5))])
        parts.append(_rect(c, u, v))
    if rng.random() < 0.5:
        c = np.array([float(rng.uniform(lo[0], hi[0])), float(-side * (hi[1] + rng.uniform(2.5, 4.0))), 1.0])
        h = np.array([float(rng.uniform(0.8, 1.5)), float(rng.uniform(0.8, 1.5)), 1.0])
        walls = [_rect(c + [0, 0, -h[2]], [h[0], 0, 0], [0, h[1], 0])]           # floor (at z = 0)
        walls += [_rect(c + [s * h[0], 0, 0], [0, h[1], 0], [0, 0, h[2]]) for s in (-1, 1)]
        walls += [_rect(c + [0, s * h[1], 0], [h[0], 0, 0], [0, 0, h[2]]) for s in (-1, 1)]
        parts.append(np.concatenate(walls))                                       # no lid: open at the top
    return parts


GA_SETS = ("--method", "ga", "--set", "optimizer.ga.population=20", "--set", "optimizer.ga.generations=10",
           "--set", "optimizer.ga.tournament=4")

DEFAULT_SEEDS = [(101, "cover_tour"), (102, "cover_tour"), (103, "cover_tour"), (104, "cover_tour"), (105, "ga")]
SLOW_SEEDS = [(s, "cover_tour") for s in range(201, 211)] + [(211, "ga"), (212, "ga"), (213, "ga")]


def _pointing(seed: int) -> str:
    """Even seeds fly ``mission.pointing = 'approach'`` (ROI pointing, pose-less points shortcut), odd ones 'stop'."""
    return "approach" if seed % 2 == 0 else "stop"


def _capture_sets(seed: int) -> list[str]:
    """Every fourth seed (all 'approach') takes photos in motion, with a short exposure so that many poses fly through."""
    if seed % 4:
        return []
    return ["--set", 'mission.capture="fly_through"', "--set", "camera.exposure_s=0.00025",
            "--set", "camera.trigger_latency_s=0.0"]


def _plan_args(method: str, seed: int) -> list[str]:
    sets = list(GA_SETS) if method == "ga" else list(FAST_PLAN_SETS)
    return ["plan", "site.toml", "--out", "out", "-q", "--no-report", *sets,
            "--set", f"mission.pointing={_pointing(seed)}", *_capture_sets(seed)]


@pytest.fixture(scope="module")
def random_runs(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> dict[int, Any]:
    """Plan every selected random scene concurrently; seed -> (scene, Run)."""
    wanted = {it.callspec.params["seed"] for it in request.session.items
              if getattr(it, "originalname", "") == "test_safety__random_structure" and hasattr(it, "callspec")}
    pool = CliPool(workers=3)
    scenes: dict[int, RandomScene] = {}
    try:
        for seed, method in DEFAULT_SEEDS + SLOW_SEEDS:
            if seed not in wanted:
                continue
            sc = RandomScene.generate(seed, method)
            d = tmp_path_factory.mktemp(f"random{seed}")
            sc.write(d)
            scenes[seed] = sc
            pool.submit(str(seed), _plan_args(method, seed), cwd=d)
        return {seed: (sc, pool.get(str(seed))) for seed, sc in scenes.items()}
    finally:
        pool.close()


@pytest.mark.parametrize("seed", [pytest.param(s, id=f"{s}-{m}-{_pointing(s)}{'-fly' if s % 4 == 0 else ''}")
                                  for s, m in DEFAULT_SEEDS]
                         + [pytest.param(s, id=f"{s}-{m}-{_pointing(s)}{'-fly' if s % 4 == 0 else ''}",
                                         marks=pytest.mark.slow) for s, m in SLOW_SEEDS])
def test_safety__random_structure(seed: int, random_runs: dict[int, Any]) -> None:
    scene, run = random_runs[seed]
    assert run.proc.returncode == 0, f"plan failed on random scene {seed}" + describe(run.proc)
    out = run.cwd / "out"
    plan = load_plan(out)
    # the zones the planner used are the ones this file wrote
    assert len(plan["no_fly_zones"]) == len(scene.zones)
    for mine, theirs in zip(scene.zones, plan["no_fly_zones"]):
        assert mine["type"] == theirs["type"]
        for k, v in mine.items():
            if k != "type":
                np.testing.assert_allclose(np.asarray(theirs[k], float), np.asarray(v, float), atol=1e-12)
    bad = check_output_folder(out, scene.truth())
    assert not bad, f"random scene {seed} ({scene.method}): {len(bad)} violation(s):\n" + "\n".join(bad[:30])


# ----------------------------------------------------------------------------------------------
# the examples (slow)


def _mesh_file_truth(name: str, path: Path, rotate_z_deg: float, translate_m: Sequence[float]) -> Truth:
    import trimesh

    m = trimesh.load(str(path), process=False, force="mesh")
    v = np.asarray(m.vertices, float)
    a = math.radians(rotate_z_deg)
    R = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    v = v @ R.T + np.asarray(translate_m, float)
    f = np.asarray(m.faces, np.int64)
    return Truth(name, Triangles.from_mesh(v, f), solids=closed_components(v, f))


def _builtin_truth() -> Truth:
    from missionplan.structure.bridge import BridgeParams, build_reference_bridge

    b = build_reference_bridge(BridgeParams())
    v, f = np.asarray(b.target.vertices, float), np.asarray(b.target.faces, np.int64)
    return Truth("builtin", Triangles.from_mesh(v, f), solids=closed_components(v, f))


def _example_truth(which: str) -> Truth:
    import tomllib

    if which == "builtin":
        return _builtin_truth()
    site = tomllib.loads((EXAMPLES / f"{which}.toml").read_text())
    m = site["model"]
    assert m.get("units", "m") == "m" and m.get("scale", 1.0) == 1.0 and m.get("up_axis", "z") == "z"
    return _mesh_file_truth(which, EXAMPLES / m["source"], m.get("rotate_z_deg", 0.0), m.get("translate_m", [0, 0, 0]))


@pytest.mark.slow
@pytest.mark.parametrize("which, limit_s, target", [("builtin", 15, 0.9), ("truss", 20, 0.9), ("beamslab", 40, 0.5)])
def test_safety__example(which: str, limit_s: int, target: float, tmp_path: Path) -> None:
    """cover_tour on each example (relative targets: the truss cannot reach 95 % of its total area)."""
    from e2e_util import run_cli

    args = ["plan", "--out", "out", "-q", "--no-report", "--method", "cover_tour",
            "--set", f"optimizer.cover_tour.time_limit_s={limit_s}", "--set", "coverage.mode=relative",
            "--set", f"coverage.target={target}"]
    if which != "builtin":
        shutil.copy2(EXAMPLES / f"{which}.toml", tmp_path / f"{which}.toml")
        shutil.copytree(EXAMPLES / "models", tmp_path / "models")
        args.insert(1, f"{which}.toml")
    proc = run_cli(args, cwd=tmp_path, timeout_s=1800)
    assert proc.returncode == 0, describe(proc)
    bad = check_output_folder(tmp_path / "out", _example_truth(which))
    assert not bad, f"{which}: {len(bad)} violation(s):\n" + "\n".join(bad[:30])


# ----------------------------------------------------------------------------------------------
# the checker itself: hand-worked cases (so a silent checker cannot pass everything)


def test_checker__flags_hand_made_violations() -> None:
    truth = Truth("unit", Triangles.of(box_triangles([0, 0, 1.5], [2, 2, 3])),
                  boxes=[(np.array([0, 0, 1.5]), np.eye(3), np.array([1, 1, 1.5]))],
                  zones=[{"type": "box", "center_m": [5, 0, 2], "size_m": [2, 2, 2], "yaw_deg": 45.0},
                         {"type": "prism", "polygon_m": [[-5, -1], [-3, 0], [-5, 1]], "z_min_m": 0, "z_max_m": 4}])
    pts = np.array([
        [1.4, 0.0, 1.0],     # 0.4 m from the x = 1 wall: too close
        [1.6, 0.0, 1.0],     # 0.6 m: fine
        [0.0, 0.0, 1.5],     # inside the box (1 m from every wall... and inside)
        [5.0, 1.3, 2.0],     # inside the yawed zone (its corner reaches y = 1.414)
        [5.0, 1.5, 2.0],     # outside it
        [-4.0, 0.0, 2.0],    # inside the prism
        [0.0, 3.0, 0.3],     # too low above the ground
    ])
    msgs = violations_points(truth, pts, "p")
    flagged = sorted({int(m.split()[1]) for m in msgs})
    assert flagged == [0, 2, 3, 5, 6], msgs
    # legs: one grazes the box edge at 0.3 m, one passes the prism between its samples, one is clean
    a = np.array([[1.3, -3.0, 3.2], [-6.0, 0.0, 3.9], [3.0, 3.0, 1.0]])
    b = np.array([[1.3, 3.0, 3.2], [-2.0, 0.0, 3.9], [3.0, -3.0, 1.0]])
    legs = violations_legs(truth, a, b, "leg")
    assert any(m.startswith("leg 0 ") and "from the structure" in m for m in legs), legs
    assert any(m.startswith("leg 1 ") and "no-fly zone 1" in m for m in legs), legs
    assert not any(m.startswith("leg 2 ") for m in legs), legs
    np.testing.assert_allclose(truth.meshes.segment_distance(a[:1], b[:1]), [math.hypot(0.3, 0.2)], rtol=1e-12)


def test_safety__takeoff_beside_a_low_obstacle(tmp_path: Path) -> None:
    from e2e_util import TINY_BOXES, run_cli, tiny_site, truth_of_boxes, write_boxes_mesh

    kerb = ((-6.9, 0.0, 0.05), (1.0, 1.0, 0.1))       # its +x face is 0.4 m from the takeoff point (-6, 0, 0)
    tiny_site(tmp_path, extra={"obstacles": [{"source": "kerb.obj"}]})
    write_boxes_mesh(tmp_path / "kerb.obj", [kerb])
    proc = run_cli(["plan", "site.toml", "--out", "out", "-q", "--no-report", *FAST_PLAN_SETS], cwd=tmp_path)
    if proc.returncode == 2 and proc.stderr.startswith("error:") and "takeoff" in proc.stderr:
        return      # refused: fine
    assert proc.returncode == 0, describe(proc)
    plan = load_plan(tmp_path / "out")
    bad = check_flown_mission(tmp_path / "out" / "mission.waypoints", plan,
                              truth_of_boxes("kerb", [*TINY_BOXES, kerb]))
    assert not bad, "\n".join(bad)
