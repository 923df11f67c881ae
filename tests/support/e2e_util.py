"""Shared helpers of the command-line end-to-end tests.

Used by tests/test_cli_errors.py, tests/test_cli_e2e.py and
tests/test_safety_invariants.py. Three kinds of helpers:

* running the ``missionplan`` console script in a subprocess (cwd = a temporary
  folder, so nothing depends on the checkout) and snapshotting folders, so a
  test can assert that a refused command wrote nothing;
* writing tiny site files (a small TOML writer) and box meshes;
* an INDEPENDENT brute-force float64 NumPy geometry: exact point-triangle,
  segment-segment and segment-triangle distances over ALL triangles (pruned
  only by an exact bounding-sphere lower bound, never sampled), Möller-Trumbore
  ray casts, closed-mesh parity tests, exact segment-vs-box and
  segment-vs-prism tests for the no-fly zones, a brute-force visibility /
  coverage recomputation, and a reader of ``mission.waypoints`` (pymavlink's
  ``mavwp.MAVWPLoader``) that turns the mission back into the local-frame
  polyline the vehicle flies.

None of it imports missionplan's geometry engine: the point is to check the
engine's results with code that shares nothing with it.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

# ----------------------------------------------------------------------------------------------
# running the command line


def cli_command() -> list[str]:
    """The console script of the running interpreter's venv (or ``python -m missionplan.cli``)."""
    exe = Path(sys.executable).with_name("missionplan")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("missionplan", path=str(Path(sys.executable).parent))
    if found:
        return [found]
    return [sys.executable, "-m", "missionplan.cli"]


def run_cli(args: Sequence[str], cwd: Path, timeout_s: float = 300.0,
            env: Mapping[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """Run ``missionplan ARGS`` in ``cwd``; stdin closed, output captured as text."""
    full_env = dict(os.environ)
    full_env.pop("PYTHONPATH", None)
    full_env.setdefault("PYTHONHASHSEED", "0")
    full_env["COLUMNS"] = "200"
    if env:
        full_env.update(env)
    return subprocess.run([*cli_command(), *map(str, args)], cwd=str(cwd), capture_output=True, text=True,
                          timeout=timeout_s, stdin=subprocess.DEVNULL, env=full_env)


@dataclass
class Run:
    """A finished command of a batch: the process, its wall time and the folder snapshot taken before it."""

    proc: subprocess.CompletedProcess[str]
    seconds: float
    before: dict[str, tuple[int, int, str]]
    cwd: Path
    folder: Path


class CliPool:
    """Run independent CLI commands concurrently (2-core machine: the interpreter start-up dominates).

    ``submit(key, args, cwd, folder)`` snapshots ``folder`` and starts the command;
    ``get(key)`` waits for it and returns a :class:`Run`.
    """

    def __init__(self, workers: int = 3) -> None:
        from concurrent.futures import ThreadPoolExecutor

        self._pool = ThreadPoolExecutor(max_workers=workers)
        self._futures: dict[str, Any] = {}

    def submit(self, key: str, args: Sequence[str], cwd: Path, folder: Path | None = None,
               timeout_s: float = 600.0) -> None:
        import time

        folder = Path(folder) if folder is not None else Path(cwd) / "out"
        before = snapshot(folder)

        def job() -> Run:
            t0 = time.monotonic()
            proc = run_cli(args, cwd=cwd, timeout_s=timeout_s)
            return Run(proc, time.monotonic() - t0, before, Path(cwd), folder)

        self._futures[key] = self._pool.submit(job)

    def get(self, key: str) -> Run:
        return self._futures[key].result()

    def __contains__(self, key: str) -> bool:
        return key in self._futures

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


def describe(proc: subprocess.CompletedProcess[str]) -> str:
    """A readable dump of a finished command for assertion messages."""
    return (f"\n$ missionplan {' '.join(proc.args[len(cli_command()):])}\nexit code {proc.returncode}\n"
            f"--- stdout ---\n{proc.stdout[-4000:]}\n--- stderr ---\n{proc.stderr[-4000:]}")


def error_lines(stderr: str) -> list[str]:
    """The stderr lines that are not logging warnings (``WARNING name: ...``) and not blank."""
    lines = [ln.strip() for ln in stderr.replace("\r", "\n").splitlines()]
    return [ln for ln in lines if ln and not ln.startswith("WARNING ")]


def assert_user_error(proc: subprocess.CompletedProcess[str], *patterns: str, code: int = 2) -> str:
    """Assert the contract of a refused command and return its ``error:`` line.

    Exit code ``code``; no traceback; exactly one stderr line (besides logged
    warnings) and it starts with ``error:``; every regex of ``patterns`` is found
    in it (case-insensitive).
    """
    import re

    info = describe(proc)
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout, "traceback printed" + info
    assert proc.returncode == code, f"exit code {proc.returncode}, expected {code}" + info
    lines = error_lines(proc.stderr)
    assert len(lines) == 1, f"expected one error line on stderr, got {len(lines)}" + info
    line = lines[0]
    assert line.startswith("error:"), "the stderr line does not start with 'error:'" + info
    for pat in patterns:
        assert re.search(pat, line, flags=re.IGNORECASE), f"error line does not match {pat!r}" + info
    return line


def snapshot(folder: Path) -> dict[str, tuple[int, int, str]]:
    """Every file under ``folder`` (recursive): relative path -> (size, mtime_ns, sha256)."""
    out: dict[str, tuple[int, int, str]] = {}
    folder = Path(folder)
    if not folder.exists():
        return out
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            st = p.stat()
            out[str(p.relative_to(folder))] = (st.st_size, st.st_mtime_ns, hashlib.sha256(p.read_bytes()).hexdigest())
    return out


def assert_unchanged(before: Mapping[str, Any], folder: Path) -> None:
    """No file under ``folder`` was added, removed or modified since ``before``."""
    after = snapshot(folder)
    added = sorted(set(after) - set(before))
    removed = sorted(set(before) - set(after))
    changed = sorted(k for k in set(before) & set(after) if before[k] != after[k])
    assert not (added or removed or changed), f"files changed in {folder}: added {added}, removed {removed}, modified {changed}"


# ----------------------------------------------------------------------------------------------
# site files and meshes


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, np.generic):
        return _toml_value(v.item())
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def to_toml(data: Mapping[str, Any]) -> str:
    """A small TOML writer: top-level scalars, tables, sub-tables and arrays of tables."""
    lines: list[str] = []

    def table(prefix: str, d: Mapping[str, Any]) -> None:
        scalars = {k: v for k, v in d.items() if not isinstance(v, Mapping)
                   and not (isinstance(v, list) and v and all(isinstance(x, Mapping) for x in v))}
        if prefix:
            lines.append(f"[{prefix}]")
        for k, v in scalars.items():
            lines.append(f"{k} = {_toml_value(v)}")
        lines.append("")
        for k, v in d.items():
            if isinstance(v, Mapping):
                table(f"{prefix}.{k}" if prefix else k, v)
            elif isinstance(v, list) and v and all(isinstance(x, Mapping) for x in v):
                for item in v:
                    lines.append(f"[[{prefix + '.' if prefix else ''}{k}]]")
                    for kk, vv in item.items():
                        lines.append(f"{kk} = {_toml_value(vv)}")
                    lines.append("")

    table("", data)
    return "\n".join(lines) + "\n"


def deep_update(base: dict[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    """Recursive dict update (returns ``base``)."""
    for k, v in extra.items():
        if isinstance(v, Mapping) and isinstance(base.get(k), dict):
            deep_update(base[k], v)
        else:
            base[k] = v
    return base


def box_rotation(yaw_deg: float = 0.0, pitch_deg: float = 0.0) -> NDArray[np.float64]:
    """(3, 3) rotation: pitch about +y, then yaw about +z (local frame)."""
    a, b = math.radians(yaw_deg), math.radians(pitch_deg)
    rz = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[math.cos(b), 0.0, math.sin(b)], [0.0, 1.0, 0.0], [-math.sin(b), 0.0, math.cos(b)]])
    return rz @ ry


def _box_parts(spec: Sequence[Any]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(center, size, rotation) of a box spec ``(center, size[, yaw_deg[, pitch_deg]])``."""
    c = np.asarray(spec[0], float)
    sz = np.asarray(spec[1], float)
    yaw = float(spec[2]) if len(spec) > 2 else 0.0
    pitch = float(spec[3]) if len(spec) > 3 else 0.0
    return c, sz, box_rotation(yaw, pitch)


def box_mesh(spec: Sequence[Any]) -> Any:
    """trimesh box of a spec ``(center, size[, yaw_deg[, pitch_deg]])``, outward winding."""
    import trimesh

    c, sz, R = _box_parts(spec)
    m = trimesh.creation.box(extents=sz)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = c
    m.apply_transform(T)
    return m


def box_triangles(center: Sequence[float], size: Sequence[float], yaw_deg: float = 0.0,
                  pitch_deg: float = 0.0) -> NDArray[np.float64]:
    """(12, 3, 3) float64: the outward-wound triangles of a (rotated) box."""
    return np.asarray(box_mesh((center, size, yaw_deg, pitch_deg)).triangles, np.float64)


def write_boxes_mesh(path: Path, boxes: Iterable[Sequence[Any]]) -> Path:
    """Write boxes ``(center, size[, yaw_deg[, pitch_deg]])`` as one mesh file (format from the suffix)."""
    import trimesh

    mesh = trimesh.util.concatenate([box_mesh(b) for b in boxes])
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mesh.export(str(path))
    return path


#: the tiny scene of the fast tests: a 4 x 2 x 3 m block and a 2 m cube beside it, on the ground.
TINY_BOXES: tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...] = (
    ((0.0, 0.0, 1.5), (4.0, 2.0, 3.0)),
    ((3.5, 0.5, 1.0), (2.0, 2.0, 2.0)),
)

#: the cover-and-tour solver on the tiny scene: under a second on its work limits alone (no wall clock,
#: so the plan is the same on a busy machine)
FAST_PLAN_SETS = ("--method", "cover_tour")

TINY_GA_SETS = (
    "--method", "ga", "--set", "optimizer.ga.population=20", "--set", "optimizer.ga.generations=10",
    "--set", "optimizer.ga.tournament=4",
)


def tiny_site(folder: Path, *, mesh_name: str = "tiny.obj", extra: Mapping[str, Any] | None = None,
              boxes: Sequence[tuple[Sequence[float], Sequence[float]]] = TINY_BOXES,
              site_name: str = "site.toml") -> Path:
    """Write the tiny scene's mesh and a site file using it into ``folder``; return the site path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_boxes_mesh(folder / mesh_name, boxes)
    data: dict[str, Any] = {
        "name": "tiny two-box site",
        "seed": 3,
        "model": {"source": mesh_name, "units": "m", "remesh_max_edge_m": 0.6, "segments": 1},
        "takeoff": {"position_m": [-6.0, 0.0, 0.0]},
        "grid": {"interval_m": 1.0},
        "coverage": {"target": 0.5},
        "optimizer": {"method": "cover_tour"},
    }
    if extra:
        deep_update(data, extra)
    site = folder / site_name
    site.write_text(to_toml(data), encoding="utf-8")
    return site


# ----------------------------------------------------------------------------------------------
# brute-force float64 geometry


def _dot(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.einsum("...k,...k->...", a, b)


def point_triangle_dist2(p: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64],
                         c: NDArray[np.float64]) -> NDArray[np.float64]:
    """Squared exact distance from points to triangles, broadcast over leading axes.

    Ericson, Real-Time Collision Detection, 5.1.5 (Voronoi regions of the
    triangle), vectorised; degenerate triangles fall back to their edges.
    ``p, a, b, c : (..., 3) float64``, metres. Returns ``(...,) float64``, m^2.
    """
    p, a, b, c = np.broadcast_arrays(p, a, b, c)
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp = p - b
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    cp = p - c
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    # default: interior (barycentric projection)
    denom = va + vb + vc
    with np.errstate(divide="ignore", invalid="ignore"):
        v = vb / denom
        w = vc / denom
    q = a + v[..., None] * ab + w[..., None] * ac
    # edge regions
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    m_bc = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
    q = np.where(m_bc[..., None], b + t_bc[..., None] * (c - b), q)
    m_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    q = np.where(m_ac[..., None], a + t_ac[..., None] * ac, q)
    m_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    q = np.where(m_ab[..., None], a + t_ab[..., None] * ab, q)
    # vertex regions
    q = np.where(((d6 >= 0) & (d5 <= d6))[..., None], c, q)
    q = np.where(((d3 >= 0) & (d4 <= d3))[..., None], b, q)
    q = np.where(((d1 <= 0) & (d2 <= 0))[..., None], a, q)
    d2_out = _dot(p - q, p - q)
    # degenerate triangles (zero area) or any NaN: distance to the three edges
    bad = ~np.isfinite(d2_out) | (np.abs(denom) <= 1e-300)
    if np.any(bad):
        pe, ae, be, ce = p[bad], a[bad], b[bad], c[bad]
        alt = np.minimum(np.minimum(point_segment_dist2(pe, ae, be), point_segment_dist2(pe, be, ce)),
                         point_segment_dist2(pe, ce, ae))
        d2_out = d2_out.copy()
        d2_out[bad] = alt
    return d2_out


def point_segment_dist2(p: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Squared distance from points to segments a-b (broadcast), ``(...,) float64``."""
    ab = b - a
    L2 = _dot(ab, ab)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(L2 > 0, _dot(p - a, ab) / np.where(L2 > 0, L2, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    q = a + t[..., None] * ab
    return _dot(p - q, p - q)


def segment_segment_dist2(p1: NDArray[np.float64], q1: NDArray[np.float64], p2: NDArray[np.float64],
                          q2: NDArray[np.float64]) -> NDArray[np.float64]:
    """Squared distance between segments p1-q1 and p2-q2 (broadcast), Ericson 5.1.9."""
    p1, q1, p2, q2 = np.broadcast_arrays(p1, q1, p2, q2)
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = _dot(d1, d1), _dot(d2, d2), _dot(d2, r)
    c, b = _dot(d1, r), _dot(d1, d2)
    eps = 1e-300
    denom = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > 1e-18 * np.maximum(a * e, eps), np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
        t = np.where(e > eps, (b * s + f) / np.where(e > eps, e, 1.0), 0.0)
        s_lo = np.where(a > eps, np.clip(-c / np.where(a > eps, a, 1.0), 0.0, 1.0), 0.0)
        s_hi = np.where(a > eps, np.clip((b - c) / np.where(a > eps, a, 1.0), 0.0, 1.0), 0.0)
    s = np.where(t < 0.0, s_lo, np.where(t > 1.0, s_hi, s))
    t = np.clip(t, 0.0, 1.0)
    # degenerate first segment: point vs second segment
    deg1 = a <= eps
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(deg1, np.where(e > eps, np.clip(f / np.where(e > eps, e, 1.0), 0.0, 1.0), 0.0), t)
    s = np.where(deg1, 0.0, s)
    c1 = p1 + s[..., None] * d1
    c2 = p2 + t[..., None] * d2
    return _dot(c1 - c2, c1 - c2)


def segment_crosses_triangle(p: NDArray[np.float64], q: NDArray[np.float64], a: NDArray[np.float64],
                             b: NDArray[np.float64], c: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Segment p-q meets the closed triangle abc (Möller-Trumbore, parameter in [0, 1]); broadcast."""
    d = q - p
    e1, e2 = b - a, c - a
    h = np.cross(d, e2)
    det = _dot(e1, h)
    scale = np.sqrt(_dot(d, d) * _dot(e1, e1) * _dot(e2, e2)) + 1e-300
    ok = np.abs(det) > 1e-14 * scale
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = p - a
    u = _dot(s, h) * inv
    qv = np.cross(s, e1)
    v = _dot(d, qv) * inv
    t = _dot(e2, qv) * inv
    return ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)


@dataclass(frozen=True)
class Triangles:
    """A soup of triangles with bounding spheres, for exact, pruned brute-force queries.

    ``tri : (m, 3, 3) float64`` metres; ``center : (m, 3)``; ``radius : (m,)``
    (circumscribing sphere about the vertex mean: every point of triangle k lies
    within ``radius[k]`` of ``center[k]``).
    """

    tri: NDArray[np.float64]
    center: NDArray[np.float64]
    radius: NDArray[np.float64]

    @classmethod
    def of(cls, tri: NDArray[np.float64]) -> "Triangles":
        tri = np.ascontiguousarray(np.asarray(tri, np.float64).reshape(-1, 3, 3))
        center = tri.mean(axis=1)
        radius = np.sqrt(((tri - center[:, None, :]) ** 2).sum(axis=2).max(axis=1)) if len(tri) else np.zeros(0)
        return cls(tri, center, radius)

    @classmethod
    def from_mesh(cls, vertices: NDArray[np.float64], faces: NDArray[np.int64]) -> "Triangles":
        v = np.asarray(vertices, np.float64)
        f = np.asarray(faces, np.int64)
        return cls.of(v[f] if len(f) else np.zeros((0, 3, 3)))

    def __len__(self) -> int:
        return int(self.tri.shape[0])

    def concat(self, other: "Triangles") -> "Triangles":
        return Triangles.of(np.concatenate([self.tri, other.tri], axis=0))

    # -- exact distance queries ------------------------------------------------------------------

    def point_distance(self, points: NDArray[np.float64], cap_m: float = np.inf) -> NDArray[np.float64]:
        """(n,) exact distance of each point to the nearest triangle, values >= ``cap_m`` reported as ``cap_m``.

        Pruning is exact: a triangle is skipped only when its bounding-sphere
        lower bound already exceeds both ``cap_m`` and the best distance found.
        """
        pts = np.asarray(points, np.float64).reshape(-1, 3)
        out = np.full(len(pts), np.inf)
        if len(self) == 0:
            return np.minimum(out, cap_m)
        for i, p in enumerate(pts):
            lb = np.linalg.norm(self.center - p, axis=1) - self.radius
            idx = np.flatnonzero(lb < cap_m) if math.isfinite(cap_m) else np.arange(len(self))
            if idx.size == 0:
                out[i] = cap_m
                continue
            t = self.tri[idx]
            d2 = point_triangle_dist2(p[None, :], t[:, 0], t[:, 1], t[:, 2])
            out[i] = math.sqrt(float(d2.min()))
        return np.minimum(out, cap_m)

    def segment_distance(self, a: NDArray[np.float64], b: NDArray[np.float64], cap_m: float = np.inf,
                         exclude: NDArray[np.bool_] | None = None) -> NDArray[np.float64]:
        """(n,) exact distance from each segment a-b to the nearest triangle, capped at ``cap_m``.

        The distance of a segment to a triangle is 0 when they meet, else the
        minimum of: both endpoints to the triangle, and the segment to each of
        the three edges (the closest pair of two disjoint convex sets has one
        point on a boundary of one of them). ``exclude (m,) bool`` leaves
        triangles out (the ground under a vertical takeoff leg).
        """
        A = np.asarray(a, np.float64).reshape(-1, 3)
        B = np.asarray(b, np.float64).reshape(-1, 3)
        out = np.full(len(A), np.inf)
        keep_all = np.ones(len(self), bool) if exclude is None else ~np.asarray(exclude, bool)
        for i in range(len(A)):
            p, q = A[i], B[i]
            mid = 0.5 * (p + q)
            half = 0.5 * float(np.linalg.norm(q - p))
            lb = np.linalg.norm(self.center - mid, axis=1) - self.radius - half
            sel = keep_all & ((lb < cap_m) if math.isfinite(cap_m) else True)
            idx = np.flatnonzero(sel)
            if idx.size == 0:
                out[i] = cap_m
                continue
            t = self.tri[idx]
            ta, tb, tc = t[:, 0], t[:, 1], t[:, 2]
            if np.any(segment_crosses_triangle(p[None], q[None], ta, tb, tc)):
                out[i] = 0.0
                continue
            d2 = np.minimum.reduce([
                point_triangle_dist2(p[None], ta, tb, tc), point_triangle_dist2(q[None], ta, tb, tc),
                segment_segment_dist2(p[None], q[None], ta, tb), segment_segment_dist2(p[None], q[None], tb, tc),
                segment_segment_dist2(p[None], q[None], tc, ta)])
            out[i] = math.sqrt(float(d2.min()))
        return np.minimum(out, cap_m)


def closed_components(vertices: NDArray[np.float64], faces: NDArray[np.int64]) -> list[Triangles]:
    """The watertight connected parts of a mesh (by shared vertex positions), as triangle soups.

    trimesh is used only to split and to decide "watertight"; the containment
    test itself is :func:`points_inside`.
    """
    import trimesh

    m = trimesh.Trimesh(vertices=np.asarray(vertices, float), faces=np.asarray(faces, np.int64), process=True)
    parts = m.split(only_watertight=False) if len(m.faces) else []
    return [Triangles.of(np.asarray(p.triangles)) for p in parts if p.is_watertight and p.volume != 0]


def points_inside(points: NDArray[np.float64], solid: Triangles, rng_seed: int = 12345) -> NDArray[np.bool_]:
    """(n,) bool: inside the closed triangle soup ``solid`` by ray-crossing parity.

    Three rays in random directions per point; the majority decides (a ray
    through an edge or vertex can miscount; points under test are far from the
    surface, so at most one of three can).
    """
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    if len(solid) == 0 or len(pts) == 0:
        return np.zeros(len(pts), bool)
    rng = np.random.default_rng(rng_seed)
    dirs = rng.normal(size=(3, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    lo = solid.tri.reshape(-1, 3).min(axis=0)
    hi = solid.tri.reshape(-1, 3).max(axis=0)
    reach = float(np.linalg.norm(hi - lo)) + 1.0
    votes = np.zeros(len(pts), np.int64)
    a, b, c = solid.tri[:, 0], solid.tri[:, 1], solid.tri[:, 2]
    for d in dirs:
        for i, p in enumerate(pts):
            if np.any(p < lo) or np.any(p > hi):
                continue
            q = p + reach * d
            hits = segment_crosses_triangle(p[None], q[None], a, b, c)
            votes[i] += int(hits.sum()) % 2
    return votes >= 2


# ----------------------------------------------------------------------------------------------
# no-fly zones (exact, closed sets)


def _box_local(p: NDArray[np.float64], center: NDArray[np.float64], yaw_deg: float) -> NDArray[np.float64]:
    y = math.radians(yaw_deg)
    cs, sn = math.cos(y), math.sin(y)
    d = p - center
    return np.stack([cs * d[..., 0] + sn * d[..., 1], -sn * d[..., 0] + cs * d[..., 1], d[..., 2]], axis=-1)


def segment_hits_box(a: NDArray[np.float64], b: NDArray[np.float64], zone: Mapping[str, Any]) -> NDArray[np.bool_]:
    """(n,) bool: segment a-b meets the closed yawed box ``zone`` (center_m, size_m, yaw_deg); Liang-Barsky."""
    A = np.asarray(a, np.float64).reshape(-1, 3)
    B = np.asarray(b, np.float64).reshape(-1, 3)
    c = np.asarray(zone["center_m"], float)
    h = 0.5 * np.asarray(zone["size_m"], float)
    la = _box_local(A, c, float(zone.get("yaw_deg", 0.0)))
    lb = _box_local(B, c, float(zone.get("yaw_deg", 0.0)))
    out = np.zeros(len(A), bool)
    for i in range(len(A)):
        t0, t1, ok = 0.0, 1.0, True
        for ax in range(3):
            o, d = la[i, ax], lb[i, ax] - la[i, ax]
            if d == 0.0:
                if abs(o) > h[ax]:
                    ok = False
                    break
                continue
            ta, tb = (-h[ax] - o) / d, (h[ax] - o) / d
            t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
            if t0 > t1:
                ok = False
                break
        out[i] = ok
    return out


def _point_in_polygon_closed(x: float, y: float, poly: NDArray[np.float64]) -> bool:
    n = len(poly)
    inside = False
    for k in range(n):
        x1, y1 = poly[k]
        x2, y2 = poly[(k + 1) % n]
        # on the edge counts as inside (closed set)
        cross = (x2 - x1) * (y - y1) - (y2 - y1) * (x - x1)
        if abs(cross) <= 1e-12 * (abs(x2 - x1) + abs(y2 - y1) + 1.0) and \
                min(x1, x2) - 1e-12 <= x <= max(x1, x2) + 1e-12 and min(y1, y2) - 1e-12 <= y <= max(y1, y2) + 1e-12:
            return True
        if (y1 > y) != (y2 > y):
            xi = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            if x < xi:
                inside = not inside
    return inside


def _segments_2d_meet(p: NDArray[np.float64], q: NDArray[np.float64], r: NDArray[np.float64], s: NDArray[np.float64]) -> bool:
    def orient(a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64]) -> float:
        return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    def on(a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64]) -> bool:
        return min(a[0], b[0]) - 1e-12 <= c[0] <= max(a[0], b[0]) + 1e-12 and \
            min(a[1], b[1]) - 1e-12 <= c[1] <= max(a[1], b[1]) + 1e-12

    o1, o2, o3, o4 = orient(p, q, r), orient(p, q, s), orient(r, s, p), orient(r, s, q)
    if ((o1 > 0) != (o2 > 0)) and ((o3 > 0) != (o4 > 0)) and o1 != 0 and o2 != 0 and o3 != 0 and o4 != 0:
        return True
    eps = 1e-12
    return ((abs(o1) <= eps and on(p, q, r)) or (abs(o2) <= eps and on(p, q, s))
            or (abs(o3) <= eps and on(r, s, p)) or (abs(o4) <= eps and on(r, s, q)))


def segment_hits_prism(a: NDArray[np.float64], b: NDArray[np.float64], zone: Mapping[str, Any]) -> NDArray[np.bool_]:
    """(n,) bool: segment a-b meets the closed vertical prism (polygon_m, z_min_m, z_max_m).

    Clip the segment to the z slab, then test the clipped 2-D segment against
    the polygon: an endpoint inside, or a crossing with an edge.
    """
    A = np.asarray(a, np.float64).reshape(-1, 3)
    B = np.asarray(b, np.float64).reshape(-1, 3)
    poly = np.asarray(zone["polygon_m"], float)
    z0, z1 = float(zone["z_min_m"]), float(zone["z_max_m"])
    out = np.zeros(len(A), bool)
    for i in range(len(A)):
        p, q = A[i], B[i]
        dz = q[2] - p[2]
        if dz == 0.0:
            if not (z0 <= p[2] <= z1):
                continue
            t0, t1 = 0.0, 1.0
        else:
            ta, tb = (z0 - p[2]) / dz, (z1 - p[2]) / dz
            t0, t1 = max(0.0, min(ta, tb)), min(1.0, max(ta, tb))
            if t0 > t1:
                continue
        c0 = (p + t0 * (q - p))[:2]
        c1 = (p + t1 * (q - p))[:2]
        if _point_in_polygon_closed(c0[0], c0[1], poly) or _point_in_polygon_closed(c1[0], c1[1], poly):
            out[i] = True
            continue
        n = len(poly)
        out[i] = any(_segments_2d_meet(c0, c1, poly[k], poly[(k + 1) % n]) for k in range(n))
    return out


def segment_hits_zone(a: NDArray[np.float64], b: NDArray[np.float64], zone: Mapping[str, Any]) -> NDArray[np.bool_]:
    """Dispatch on ``zone["type"]`` (plan.json's ``no_fly_zones`` entries)."""
    kind = zone.get("type", "box")
    if kind == "box":
        return segment_hits_box(a, b, zone)
    if kind == "prism":
        return segment_hits_prism(a, b, zone)
    raise ValueError(f"unknown zone type {kind!r}")


# ----------------------------------------------------------------------------------------------
# brute-force visibility and coverage


def face_geometry(vertices: NDArray[np.float64], faces: NDArray[np.int64]) -> tuple[NDArray[np.float64], ...]:
    """Centroids (f, 3), unit normals (f, 3) (right-hand winding) and areas (f,) of a mesh."""
    t = np.asarray(vertices, np.float64)[np.asarray(faces, np.int64)]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    nn = np.linalg.norm(n, axis=1)
    area = 0.5 * nn
    unit = n / np.where(nn > 0, nn, 1.0)[:, None]
    return t.mean(axis=1), unit, area


def brute_view_count(points: NDArray[np.float64], target_v: NDArray[np.float64], target_f: NDArray[np.int64],
                     obstacle_tris: NDArray[np.float64], *, visible_distance_m: float, max_incidence_deg: float,
                     double_sided: bool = False, edge_tol: float = 1e-9,
                     pitch_range_deg: tuple[float, float] | None = None) -> NDArray[np.int64]:
    """(f,) int64: how many of the DISTINCT ``points`` see each target face, by the three rules.

    (1) ``|c_j - p| <= visible_distance_m``; (2) angle(n_j, p - c_j) <=
    ``max_incidence_deg`` (absolute cosine when ``double_sided``); (3) the
    segment p -> c_j meets no other triangle (target or obstacle), with a
    conservative tolerance: barycentric coordinates within ``edge_tol`` of an
    edge count as a hit, and any hit at a parameter t in [0, 1 - 1e-12] blocks.
    ``pitch_range_deg`` (lo, hi), already widened by the half vertical FOV,
    additionally requires the pitch of c_j - p to lie in it.
    """
    pts = np.unique(np.asarray(points, np.float64).reshape(-1, 3), axis=0)
    cen, nrm, _ = face_geometry(target_v, target_f)
    tgt = np.asarray(target_v, np.float64)[np.asarray(target_f, np.int64)]
    obs = np.asarray(obstacle_tris, np.float64).reshape(-1, 3, 3)
    allt = np.concatenate([tgt, obs], axis=0)
    nt = len(tgt)
    a_all, b_all, c_all = allt[:, 0], allt[:, 1], allt[:, 2]
    tcen = allt.mean(axis=1)
    trad = np.sqrt(((allt - tcen[:, None]) ** 2).sum(axis=2).max(axis=1))
    cos_max = math.cos(math.radians(max_incidence_deg))
    count = np.zeros(nt, np.int64)
    for p in pts:
        d = p - cen
        dist = np.linalg.norm(d, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            cosang = _dot(nrm, d) / np.where(dist > 0, dist, 1.0)
        if double_sided:
            cosang = np.abs(cosang)
        cand = np.flatnonzero((dist <= visible_distance_m) & (cosang >= cos_max - 1e-12) & (dist > 0))
        if pitch_range_deg is not None and cand.size:
            v = cen[cand] - p
            pitch = np.degrees(np.arctan2(v[:, 2], np.linalg.norm(v[:, :2], axis=1)))
            cand = cand[(pitch >= pitch_range_deg[0] - 1e-9) & (pitch <= pitch_range_deg[1] + 1e-9)]
        if cand.size == 0:
            continue
        # occluders that can meet any sight segment from p of length <= visible distance
        occ = np.flatnonzero(np.linalg.norm(tcen - p, axis=1) - trad <= visible_distance_m + 1e-9)
        oa, ob, oc = a_all[occ], b_all[occ], c_all[occ]
        e1, e2 = ob - oa, oc - oa
        s = p - oa                                   # (o, 3)
        qv = np.cross(s, e1)                          # (o, 3)
        for chunk in np.array_split(cand, max(1, cand.size * occ.size // 2_000_000 + 1)):
            dvec = cen[chunk] - p                      # (k, 3): sight segments p -> c_j
            h = np.cross(dvec[:, None, :], e2[None, :, :])   # (k, o, 3)
            det = _dot(e1[None], h)
            scale = np.linalg.norm(dvec, axis=1)[:, None] * np.linalg.norm(e1, axis=1)[None] * np.linalg.norm(e2, axis=1)[None]
            ok = np.abs(det) > 1e-14 * (scale + 1e-300)
            inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
            u = _dot(s[None], h) * inv
            v = _dot(dvec[:, None, :], qv[None]) * inv
            t = _dot(e2, qv)[None, :] * inv
            hit = ok & (u >= -edge_tol) & (v >= -edge_tol) & (u + v <= 1 + edge_tol) & (t >= 0) & (t <= 1 - 1e-12)
            hit &= occ[None, :] != chunk[:, None]          # the face itself does not block
            blocked = hit.any(axis=1)
            count[chunk[~blocked]] += 1
    return count


def coverage_from_counts(view_count: NDArray[np.int64], weight: NDArray[np.int64], area: NDArray[np.float64]) -> float:
    """Eq. 2: area of faces with ``view_count >= weight`` over the total area."""
    covered = np.asarray(view_count) >= np.asarray(weight)
    return float(np.asarray(area)[covered].sum() / np.asarray(area).sum())


# ----------------------------------------------------------------------------------------------
# reading a mission back


#: MAV_CMD ids of navigation commands that carry a position.
NAV_WAYPOINT, NAV_RTL, NAV_LAND, NAV_TAKEOFF = 16, 20, 21, 22
NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME, NAV_SPLINE_WAYPOINT = 17, 18, 19, 82
POSITION_NAV = {NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME, NAV_SPLINE_WAYPOINT}


@dataclass(frozen=True)
class FlownMission:
    """What the vehicle flies, in the local frame.

    ``polyline_m (k, 3)``: every position it passes through in order (home on
    the ground, top of the takeoff climb, each waypoint, the point above the
    landing point, the landing point on the ground). ``commands``: the MAV_CMD
    of every item after home. ``vertical_takeoff`` / ``vertical_landing`` are
    the indices of the first and last legs of ``polyline_m``.
    """

    home_m: NDArray[np.float64]
    polyline_m: NDArray[np.float64]
    commands: tuple[int, ...]
    frames: tuple[int, ...]
    takeoff_latlon: tuple[float, float]
    land_latlon: tuple[float, float]
    pass_through: tuple[int, ...] = ()      # polyline vertices of hold-free waypoints a waypoint follows


def read_flown_mission(path: Path, frame: Any) -> FlownMission:
    """Read ``mission.waypoints`` with pymavlink's MAVWPLoader and rebuild the flown polyline.

    Item 0 is home (AMSL). Altitudes of frame 3 (GLOBAL_RELATIVE_ALT) are
    relative to home, frame 0 (GLOBAL) is AMSL. NAV_TAKEOFF climbs vertically
    at home to its altitude; NAV_LAND flies level to its lat/lon (or stays,
    when 0/0) and descends vertically to home's altitude (the ground).
    """
    from pymavlink import mavwp

    loader = mavwp.MAVWPLoader()
    n = loader.load(str(path))
    assert n >= 2, f"{path}: only {n} items"
    items = [loader.wp(i) for i in range(loader.count())]
    home = items[0]
    home_amsl = float(home.z)
    home_geo = np.array([[float(home.x), float(home.y), home_amsl]])
    home_m = frame.from_wgs84(home_geo)[0]
    poly: list[NDArray[np.float64]] = [home_m]
    cmds: list[int] = []
    frames: list[int] = []
    take_ll = land_ll = (math.nan, math.nan)
    wp_hold: dict[int, float] = {}          # polyline index -> hold of the NAV_WAYPOINT that put it there

    def amsl(it: Any) -> float:
        if it.frame in (3, 6):   # GLOBAL_RELATIVE_ALT(_INT)
            return home_amsl + float(it.z)
        if it.frame in (0, 5):   # GLOBAL(_INT)
            return float(it.z)
        raise AssertionError(f"item {it.seq}: frame {it.frame} not expected in a mission")

    for it in items[1:]:
        cmds.append(int(it.command))
        frames.append(int(it.frame))
        cur = poly[-1]
        cur_geo = frame.to_wgs84(cur[None])[0]
        if it.command == NAV_TAKEOFF:
            take_ll = (float(it.x), float(it.y))
            top = frame.from_wgs84(np.array([[home_geo[0, 0], home_geo[0, 1], amsl(it)]]))[0]
            poly.append(top)
        elif it.command in POSITION_NAV:
            lat, lon = float(it.x), float(it.y)
            if lat == 0.0 and lon == 0.0:
                lat, lon = cur_geo[0], cur_geo[1]
            poly.append(frame.from_wgs84(np.array([[lat, lon, amsl(it)]]))[0])
            if it.command == 16:
                wp_hold[len(poly) - 1] = float(it.param1)
        elif it.command == NAV_LAND:
            land_ll = (float(it.x), float(it.y))
            lat, lon = land_ll
            if lat == 0.0 and lon == 0.0:
                lat, lon = cur_geo[0], cur_geo[1]
            above = frame.from_wgs84(np.array([[lat, lon, cur_geo[2]]]))[0]
            if np.linalg.norm(above - cur) > 1e-6:
                poly.append(above)
            poly.append(frame.from_wgs84(np.array([[lat, lon, home_amsl]]))[0])
        elif it.command == NAV_RTL:
            raise AssertionError(f"item {it.seq}: the mission uses RTL")
        elif 16 <= it.command < 80 or it.command in (82, 83, 84, 85, 92, 94, 95):
            raise AssertionError(f"item {it.seq}: unexpected NAV command {it.command}")
        # DO_ / CONDITION_ / IMAGE_ items do not move the vehicle
    P = np.array(poly)
    passing = tuple(i for i, h in wp_hold.items() if h <= 0.0 and (i + 1) in wp_hold
                    and np.linalg.norm(P[i + 1] - P[i]) >= 0.05 and np.linalg.norm(P[i] - P[i - 1]) >= 0.05)
    return FlownMission(home_m=home_m, polyline_m=P, commands=tuple(cmds), frames=tuple(frames),
                        takeoff_latlon=take_ll, land_latlon=land_ll, pass_through=passing)


def frame_of_plan(plan: Mapping[str, Any]) -> Any:
    """The geo.LocalFrame of a plan.json's anchor."""
    from geo import GeoAnchor, LocalFrame

    a = plan["anchor"]
    return LocalFrame.from_anchor(GeoAnchor(lat_deg=a["lat_deg"], lon_deg=a["lon_deg"], alt_amsl_m=a["alt_amsl_m"],
                                            heading_deg=a["heading_deg"]))


def load_plan(folder: Path) -> dict[str, Any]:
    """plan.json of an output folder."""
    return json.loads((Path(folder) / "plan.json").read_text(encoding="utf-8"))


def strip_timings(obj: Any) -> Any:
    """A plan dict without its wall-clock figures (for determinism comparisons).

    Removes ``timings_s`` wherever it appears (the top level and the optimiser's
    extras) and ``seconds`` of the statistics blocks.
    """
    if isinstance(obj, dict):
        return {k: strip_timings(v) for k, v in obj.items() if k not in ("timings_s", "seconds")}
    if isinstance(obj, list):
        return [strip_timings(v) for v in obj]
    return obj


# ----------------------------------------------------------------------------------------------
# safety checks against an independent truth

#: slack for positions read back from a mission file: none. The file's quantisation (8 decimals of a degree
#: ~1.1 mm, altitude 1 um) is inside the planner's 3 cm rounding margin, so the written positions keep the
#: full safety distance (issue: a plan point exactly 0.5 m from a face was written 0.49963 m from it).
FILE_SLACK_M = 0.0


@dataclass
class Truth:
    """Input geometry of a scene in the local frame (independent of the planner's processing)."""

    name: str
    meshes: Triangles                       # target + obstacles, ground excluded
    boxes: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)  # solids: (center, R, half)
    solids: list[Triangles] = field(default_factory=list)                      # closed solids: triangle soups
    zones: list[dict[str, Any]] = field(default_factory=list)
    ground_z_m: float | None = 0.0
    safety_m: float = 0.5

    def inside(self, pts: np.ndarray) -> np.ndarray:
        """(n,) bool: strictly inside one of the solids (exact for boxes, ray parity for soups)."""
        pts = np.asarray(pts, float).reshape(-1, 3)
        out = np.zeros(len(pts), bool)
        for c, R, half in self.boxes:
            loc = (pts - c) @ R          # coordinates along the box's own axes
            out |= np.all(np.abs(loc) < half, axis=1)
        for s in self.solids:
            out |= points_inside(pts, s)
        return out


def truth_of_boxes(name: str, boxes: Sequence[Sequence[Any]], zones: Sequence[Mapping[str, Any]] = (),
                   safety_m: float = 0.5) -> Truth:
    """The truth of a scene of boxes ``(center, size[, yaw_deg[, pitch_deg]])`` on the ground plane z = 0."""
    tris = np.concatenate([np.asarray(box_mesh(b).triangles, np.float64) for b in boxes])
    solids = []
    for b in boxes:
        c, sz, R = _box_parts(b)
        solids.append((c, R, sz / 2))
    return Truth(name, Triangles.of(tris), boxes=solids, zones=[dict(z) for z in zones], safety_m=safety_m)


def violations_points(truth: Truth, pts: np.ndarray, what: str, slack_m: float = 0.0) -> list[str]:
    """One message per point closer than the safety distance to a mesh or the ground, in a zone, or inside a solid."""
    pts = np.asarray(pts, float).reshape(-1, 3)
    bad: list[str] = []
    s = truth.safety_m - slack_m
    d = truth.meshes.point_distance(pts, cap_m=truth.safety_m + 1.0)
    for i in np.flatnonzero(d < s):
        bad.append(f"{what} {i} at {pts[i].round(4).tolist()}: {d[i]:.4f} m from the structure (< {truth.safety_m})")
    if truth.ground_z_m is not None:
        h = pts[:, 2] - truth.ground_z_m
        for i in np.flatnonzero(h < s):
            bad.append(f"{what} {i} at {pts[i].round(4).tolist()}: {h[i]:.4f} m above the ground (< {truth.safety_m})")
    for zi, z in enumerate(truth.zones):
        for i in np.flatnonzero(segment_hits_zone(pts, pts, z)):
            bad.append(f"{what} {i} at {pts[i].round(4).tolist()}: inside no-fly zone {zi}")
    for i in np.flatnonzero(truth.inside(pts)):
        bad.append(f"{what} {i} at {pts[i].round(4).tolist()}: inside a closed mesh")
    return bad


def violations_legs(truth: Truth, a: np.ndarray, b: np.ndarray, what: str, slack_m: float = 0.0,
                    ground_exempt: Sequence[int] = ()) -> list[str]:
    """One message per leg a->b closer than the safety distance to a mesh or the ground, or touching a zone.

    ``ground_exempt``: leg indices whose ground clearance is not required (the vertical takeoff / landing legs).
    """
    a = np.asarray(a, float).reshape(-1, 3)
    b = np.asarray(b, float).reshape(-1, 3)
    bad: list[str] = []
    s = truth.safety_m - slack_m
    d = truth.meshes.segment_distance(a, b, cap_m=truth.safety_m + 1.0)
    for i in np.flatnonzero(d < s):
        bad.append(f"{what} {i} {a[i].round(3).tolist()} -> {b[i].round(3).tolist()}: {d[i]:.4f} m from the structure")
    if truth.ground_z_m is not None:
        h = np.minimum(a[:, 2], b[:, 2]) - truth.ground_z_m
        for i in np.flatnonzero(h < s):
            if i not in ground_exempt:
                bad.append(f"{what} {i} {a[i].round(3).tolist()} -> {b[i].round(3).tolist()}: {h[i]:.4f} m above ground")
    for zi, z in enumerate(truth.zones):
        for i in np.flatnonzero(segment_hits_zone(a, b, z)):
            bad.append(f"{what} {i} {a[i].round(3).tolist()} -> {b[i].round(3).tolist()}: crosses no-fly zone {zi}")
    return bad


def flies_past_poseless_points(plan: Mapping[str, Any]) -> bool:
    """The plan's missions fly straight past pose-less path points (``mission.pointing`` 'approach', the
    ArduPilot default when unset)."""
    mission = plan.get("settings", {}).get("mission", {})
    pointing = mission.get("pointing") or ("approach" if mission.get("firmware", "ardupilot") == "ardupilot"
                                           else "stop")
    return pointing == "approach"


def check_flown_mission(wp: Path, plan: Mapping[str, Any], truth: "Truth", path_m: NDArray[np.float64] | None = None,
                        takeoff_m: NDArray[np.float64] | None = None) -> list[str]:
    """Safety violations of one mission file as flown (see tests/test_safety_invariants.py for the rules).

    ``path_m``: inspection points the mission must pass through (within 1 cm); None skips that check.
    ``takeoff_m``: the sortie's launch point (default: the plan's takeoff).
    """
    bad: list[str] = []
    takeoff = np.asarray(plan["takeoff"]["local_m"] if takeoff_m is None else takeoff_m, float)
    fm = read_flown_mission(wp, frame_of_plan(plan))
    nav = [c for c in fm.commands if c in (16, 17, 18, 19, 20, 21, 22, 82)]
    if not nav or nav[0] != 22:
        bad.append(f"the mission does not start with NAV_TAKEOFF: first NAV command {nav[:1]}")
    if not nav or nav[-1] != 21:
        bad.append(f"the mission does not end with NAV_LAND: last NAV command {nav[-1:]}")
    if 20 in fm.commands:
        bad.append("the mission uses RTL")
    if np.linalg.norm(fm.home_m[:2] - takeoff[:2]) > 0.01 or abs(fm.home_m[2] - takeoff[2]) > 0.01:
        bad.append(f"home {fm.home_m.round(4).tolist()} is not the takeoff point {takeoff.tolist()}")
    home_ll = frame_of_plan(plan).to_wgs84(fm.home_m[None])[0]
    for label, ll in (("takeoff", fm.takeoff_latlon), ("land", fm.land_latlon)):
        if not (ll == (0.0, 0.0) or (abs(ll[0] - home_ll[0]) < 2e-7 and abs(ll[1] - home_ll[1]) < 2e-7)):
            bad.append(f"{label} item at {ll}, not at the takeoff point {home_ll[:2].tolist()}")
    poly = fm.polyline_m
    if np.linalg.norm(poly[-1] - fm.home_m) > 0.01:
        bad.append(f"the mission ends at {poly[-1].round(3).tolist()}, not on the takeoff point")
    last = len(poly) - 2
    for k in (0, last):
        v = poly[k + 1] - poly[k]
        if np.hypot(v[0], v[1]) > 0.01:
            bad.append(f"mission leg {k} at the takeoff point is not vertical")
    bad += violations_points(truth, poly[1:-1], "mission position", slack_m=FILE_SLACK_M)
    bad += violations_legs(truth, poly[:-1], poly[1:], "mission leg", slack_m=FILE_SLACK_M, ground_exempt=[0, last])
    # a waypoint flown through is a rounded corner: ArduCopter's blended target stays in the parallelogram
    # C - r d_in + q d_out (r, q up to half of each leg, exporters/corners.py); 9 segments across it, 1/8 apart,
    # must keep the safety distance too (a sampled check, by this file's exact segment distance)
    for i in fm.pass_through:
        vin, vout = 0.5 * (poly[i] - poly[i - 1]), 0.5 * (poly[i + 1] - poly[i])
        f = np.linspace(0.0, 1.0, 9)[:, None]
        sa = poly[i] - f * vin
        bad += violations_legs(truth, sa, sa + vout, f"rounded corner at mission position {i}", slack_m=FILE_SLACK_M)
    # the mission passes through every inspection path point (merged points lie on the merged legs); with
    # mission.pointing = 'approach' (the ArduPilot default) through every pose-bearing one: pose-less points
    # are flown past where the straight leg is clear, and those legs are checked above like every other
    a, b = poly[:-1], poly[1:]
    must = np.zeros((0, 3)) if path_m is None else np.asarray(path_m, float).reshape(-1, 3)
    if len(must) and flies_past_poseless_points(plan):
        at = np.asarray([q["local_m"] for q in plan.get("poses", [])], float).reshape(-1, 3)
        keep = [i for i, p in enumerate(must) if len(at) and np.min(np.linalg.norm(at - p, axis=1)) < 1e-6]
        must = must[keep]
    for i, p in enumerate(must):
        ab = b - a
        L2 = np.einsum("ij,ij->i", ab, ab)
        t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.where(L2 > 0, L2, 1), 0, 1)
        dmin = float(np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1)))
        if dmin > 0.01:
            bad.append(f"path point {i} {p.tolist()} is not on the flown mission ({dmin:.3f} m away)")
            break
    return bad
