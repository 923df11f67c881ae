"""report.html: one self-contained interactive 3-D view of a planner output folder.

The file inlines plotly.js (no CDN, no web font, no network request of any
kind) and the PNG plots (base64), so it opens offline in any browser. Layers,
one plotly trace each (toggled from the legend): the structure coloured by
how many poses see each face, faces no pose sees (magenta), focused-zone
outlines, obstacles and ground (faint grey), no-fly zones (translucent
volumes), the inspection path, the transit legs, the takeoff point, the
camera poses (frustums) and the viewpoints (hover: index, position, poses).

Large models are decimated for DISPLAY only (vertex clustering that merges
faces and averages their values by area, :func:`cluster_decimate`); the
planning mesh in scene.npz is never touched.
"""

from __future__ import annotations

import base64
import html
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import plotly.graph_objects as go
import plotly.io as pio
from numpy.typing import NDArray

from missionplan.io import write_text_atomic
from missionplan.errors import ConfigError
from missionplan.arrays import readonly
from missionplan.report.plots import PLOT_FILES, write_plots
from missionplan.report.scene import OutputFolder, estimated_flight_time, load_output, path_distance_m

__all__ = ["DisplayMesh", "cluster_decimate", "build_figure", "write_report", "REPORT_FILE"]

log = logging.getLogger(__name__)

REPORT_FILE = "report.html"
NEVER_SEEN_COLOUR = "#ff00ff"
FOCUS_COLOUR = "#ff7f0e"
PATH_COLOUR = "#1f77b4"
TRANSIT_COLOUR = "#2ca02c"
#: one colour per sortie (Okabe-Ito, colour-blind safe; repeats after eight)
SORTIE_COLOURS = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#F0E442", "#000000")
UNFLOWN_COLOUR = "#9e9e9e"
POSE_COLOUR = "#222222"
NFZ_COLOUR = "#d62728"
OBSTACLE_COLOUR = "#9a9a9a"
#: plotly colorscale of the pose count: reversed viridis without its darkest end (1 pose yellow,
#: many poses blue); never-seen faces are a separate magenta trace
POSE_COLORSCALE = [[0.0, "#fde725"], [0.25, "#90d743"], [0.5, "#35b779"], [0.75, "#21918c"],
                   [1.0, "#31688e"]]
_FONT = "system-ui, -apple-system, 'Segoe UI', Roboto, 'Helvetica Neue', Arial, sans-serif"


@dataclass(frozen=True, eq=False)
class DisplayMesh:
    """A mesh reduced for display, with per-face values carried over.

    Attributes
    ----------
    vertices_m : (v, 3) float64
    faces : (f, 3) int64
    values : dict of str to (f,) float64
        Area-weighted means of the input per-face values over the merged faces.
    cell_m : float
        Vertex clustering cell size, metres (0 when the mesh was not reduced).
    """

    vertices_m: NDArray[np.float64]
    faces: NDArray[np.int64]
    values: dict[str, NDArray[np.float64]]
    cell_m: float


def cluster_decimate(
    vertices_m: NDArray[np.float64],
    faces: NDArray[np.integer[Any]],
    face_values: dict[str, NDArray[np.float64]] | None = None,
    max_faces: int = 150_000,
    *,
    face_area_m2: NDArray[np.float64] | None = None,
) -> DisplayMesh:
    """Reduce a triangle mesh to at most ``max_faces`` faces by vertex clustering (display only).

    Vertices are snapped to a cubic grid (each cluster becomes its mean vertex);
    faces that collapse are dropped and faces that land on the same vertex triple
    are merged, their values averaged by area. The cell grows by 1.25x until the
    face budget holds. A mesh already within the budget is returned unchanged.

    Parameters
    ----------
    vertices_m : (v, 3) float64
        Metres.
    faces : (f, 3) int
        Vertex indices.
    face_values : dict of str to (f,) float64, optional
        Per-face values to carry over (e.g. pose counts, 0/1 masks: a merged
        mask value is the area share of its members flagged).
    max_faces : int
        Face budget, >= 1.
    face_area_m2 : (f,) float64, optional
        Face areas (computed when absent).

    Returns
    -------
    DisplayMesh

    Raises
    ------
    ConfigError
        When ``max_faces`` < 1 or a value array has the wrong length.
    """
    v = np.asarray(vertices_m, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    vals = {k: np.asarray(a, dtype=np.float64).reshape(-1) for k, a in (face_values or {}).items()}
    if max_faces < 1:
        raise ConfigError(f"max_display_faces must be >= 1, got {max_faces}")
    for k, a in vals.items():
        if a.shape != (len(f),):
            raise ConfigError(f"face value {k!r} has {a.shape[0]} entries for {len(f)} faces")
    if len(f) <= max_faces:
        return DisplayMesh(readonly(v), readonly(f), {k: readonly(a) for k, a in vals.items()}, 0.0)
    if face_area_m2 is None:
        tri = v[f]
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    else:
        area = np.asarray(face_area_m2, dtype=np.float64).reshape(-1)
    weight = area + 1e-12
    lo = v.min(axis=0)
    cell = math.sqrt(2.0 * float(area.sum()) / max_faces) * 0.7
    if not cell > 0:
        cell = float(np.ptp(v, axis=0).max()) / math.sqrt(max_faces) or 1.0
    for _ in range(60):
        key = np.floor((v - lo) / cell).astype(np.int64)
        dims = key.max(axis=0) + 1
        flat = np.ravel_multi_index(key.T, dims)
        uniq_cells, vid = np.unique(flat, return_inverse=True)
        nf = vid[f]
        ok = (nf[:, 0] != nf[:, 1]) & (nf[:, 1] != nf[:, 2]) & (nf[:, 0] != nf[:, 2])
        srt = np.sort(nf[ok], axis=1)
        n_c = len(uniq_cells)
        tri_key = (srt[:, 0] * n_c + srt[:, 1]) * n_c + srt[:, 2]
        uniq_tri, first, inv = np.unique(tri_key, return_index=True, return_inverse=True)
        if len(uniq_tri) <= max_faces:
            break
        cell *= 1.25
    cnt = np.bincount(vid, minlength=n_c).astype(np.float64)
    new_v = np.stack([np.bincount(vid, weights=v[:, a], minlength=n_c) / cnt for a in range(3)], axis=1)
    new_f = nf[ok][first]  # keep the winding of one member face
    w_ok = weight[ok]
    w_sum = np.bincount(inv, weights=w_ok, minlength=len(uniq_tri))
    new_vals = {
        k: readonly(np.bincount(inv, weights=w_ok * a[ok], minlength=len(uniq_tri)) / w_sum)
        for k, a in vals.items()
    }
    used = np.unique(new_f)
    remap = np.full(n_c, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    log.info("display mesh: %d -> %d faces (vertex clustering, cell %.2f m)", len(f), len(new_f), cell)
    return DisplayMesh(readonly(new_v[used]), readonly(remap[new_f]), new_vals, float(cell))


def _mesh_trace(mesh: DisplayMesh, mask: NDArray[np.bool_] | None, **kw: Any) -> go.Mesh3d:
    faces = mesh.faces if mask is None else mesh.faces[mask]
    used = np.unique(faces)
    remap = np.zeros(len(mesh.vertices_m), dtype=np.int64)
    remap[used] = np.arange(len(used))
    vtx = mesh.vertices_m[used].astype(np.float32)
    ff = remap[faces].astype(np.int32)
    return go.Mesh3d(x=vtx[:, 0], y=vtx[:, 1], z=vtx[:, 2], i=ff[:, 0], j=ff[:, 1], k=ff[:, 2], **kw)


def _segments(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float32]:
    """(n, 3) start and end points -> (3n, 3) float32 polyline with NaN gaps (one line trace)."""
    out = np.full((len(a) * 3, 3), np.nan, dtype=np.float32)
    out[0::3] = a
    out[1::3] = b
    return out


def _outline_edges(faces: NDArray[np.integer[Any]], mask: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Boundary edges (used once) of the faces in ``mask``; all their edges when the set is closed."""
    sel = np.asarray(faces, dtype=np.int64)[mask]
    if len(sel) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    edges = np.sort(np.concatenate([sel[:, [0, 1]], sel[:, [1, 2]], sel[:, [2, 0]]]), axis=1)
    uniq, counts = np.unique(edges, axis=0, return_counts=True)
    boundary = uniq[counts == 1]
    return boundary if len(boundary) else uniq


def _triangulate_polygon(poly: NDArray[np.float64]) -> list[tuple[int, int, int]]:
    """Ear-clipping triangulation of a simple polygon (any winding), (n, 2) -> index triples."""
    n = len(poly)
    idx = list(range(n))
    area2 = float(np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1]))
    if area2 < 0:
        idx.reverse()
    tris: list[tuple[int, int, int]] = []

    def cross(o: int, a: int, b: int) -> float:
        return float((poly[a, 0] - poly[o, 0]) * (poly[b, 1] - poly[o, 1])
                     - (poly[a, 1] - poly[o, 1]) * (poly[b, 0] - poly[o, 0]))

    guard = 0
    while len(idx) > 3 and guard < 10 * n * n:
        guard += 1
        for t in range(len(idx)):
            a, b, c = idx[t - 1], idx[t], idx[(t + 1) % len(idx)]
            if cross(a, b, c) <= 1e-12:
                continue
            inside = False
            for p in idx:
                if p in (a, b, c):
                    continue
                if cross(a, b, p) >= 0 and cross(b, c, p) >= 0 and cross(c, a, p) >= 0:
                    inside = True
                    break
            if not inside:
                tris.append((a, b, c))
                idx.pop(t)
                break
        else:  # degenerate polygon: fan the rest
            break
    for t in range(1, len(idx) - 1):
        tris.append((idx[0], idx[t], idx[t + 1]))
    return tris


def _zone_geometry(zones: list[dict[str, Any]]) -> tuple[NDArray[np.float64], NDArray[np.int64],
                                                         NDArray[np.float32]]:
    """No-fly zones -> (vertices, triangles, edge polyline) of closed translucent volumes."""
    verts: list[NDArray[np.float64]] = []
    tris: list[NDArray[np.int64]] = []
    edges_a: list[NDArray[np.float64]] = []
    edges_b: list[NDArray[np.float64]] = []
    n_v = 0
    for zone in zones:
        kind = zone.get("type")
        if kind == "box":
            c = np.asarray(zone["center_m"], dtype=np.float64)
            s = np.asarray(zone["size_m"], dtype=np.float64) / 2
            yaw = math.radians(float(zone.get("yaw_deg", 0.0)))
            corners2 = np.array([[-s[0], -s[1]], [s[0], -s[1]], [s[0], s[1]], [-s[0], s[1]]])
            rot = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
            poly = corners2 @ rot.T + c[:2]
            z0, z1 = c[2] - s[2], c[2] + s[2]
        elif kind == "prism":
            poly = np.asarray(zone["polygon_m"], dtype=np.float64).reshape(-1, 2)
            z0, z1 = float(zone["z_min_m"]), float(zone["z_max_m"])
            if len(poly) > 1 and np.allclose(poly[0], poly[-1]):
                poly = poly[:-1]
        else:
            log.warning("no-fly zone of unknown type %r not drawn", kind)
            continue
        m = len(poly)
        if m < 3:
            continue
        bottom = np.column_stack([poly, np.full(m, z0)])
        top = np.column_stack([poly, np.full(m, z1)])
        verts.append(np.concatenate([bottom, top]))
        cap = np.asarray(_triangulate_polygon(poly), dtype=np.int64)
        ring = np.arange(m)
        nxt = (ring + 1) % m
        walls = np.concatenate([np.stack([ring, nxt, nxt + m], 1), np.stack([ring, nxt + m, ring + m], 1)])
        tris.append(np.concatenate([cap, cap[:, ::-1] + m, walls]) + n_v)
        n_v += 2 * m
        edges_a += [bottom, top, bottom]
        edges_b += [bottom[nxt], top[nxt], top]
    if not verts:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), np.zeros((0, 3), dtype=np.float32)
    return (np.concatenate(verts), np.concatenate(tris),
            _segments(np.concatenate(edges_a), np.concatenate(edges_b)))


def _frustums(pos: NDArray[np.float64], direction: NDArray[np.float64], depth_m: float,
              half_angle_deg: float) -> NDArray[np.float32]:
    """Camera pyramids (apex at the camera, square base ``depth_m`` ahead) as one NaN-gapped polyline."""
    if len(pos) == 0:
        return np.zeros((0, 3), dtype=np.float32)
    d = direction / np.maximum(np.linalg.norm(direction, axis=1), 1e-12)[:, None]
    ref = np.where(np.abs(d[:, 2:3]) > 0.95, [[1.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
    u = np.cross(d, ref)
    u /= np.linalg.norm(u, axis=1)[:, None]
    w = np.cross(u, d)
    r = depth_m * math.tan(math.radians(min(half_angle_deg, 80.0)))
    base = pos + depth_m * d
    corners = [base + r * (su * u + sw * w) for su, sw in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
    starts = [pos] * 4 + corners + [pos]
    ends = corners + corners[1:] + corners[:1] + [base]
    return _segments(np.concatenate(starts), np.concatenate(ends))


def _fov_deg(plan: dict[str, Any]) -> float:
    cam = (plan.get("settings") or {}).get("camera") or {}
    for key in ("fov_deg", "fov_h_deg", "field_of_view_deg"):
        v = cam.get(key)
        if isinstance(v, (int, float)) and 0 < v < 180:
            return float(v)
    return 90.0


def build_figure(folder: OutputFolder, *, max_display_faces: int = 150_000,
                 title: str | None = None) -> go.Figure:
    """The report's interactive 3-D figure (one trace per layer, each its own legend group).

    Parameters
    ----------
    folder : OutputFolder
        From :func:`missionplan.report.scene.load_output`.
    max_display_faces : int
        Face budget of the displayed structure (the obstacles get a fifth of it).
    title : str, optional
        Figure title; defaults to the site name.

    Returns
    -------
    plotly.graph_objects.Figure
    """
    if max_display_faces < 1:
        raise ConfigError(f"max_display_faces must be >= 1, got {max_display_faces}")
    fig = go.Figure()
    pose_count = folder.pose_count.astype(np.float64)
    display = cluster_decimate(
        folder.target_vertices_m, folder.target_faces,
        {"pose_count": pose_count, "unseen": (folder.pose_count == 0).astype(np.float64)},
        max_display_faces, face_area_m2=folder.face_area_m2)
    unseen = display.values["unseen"] >= 0.5
    cmax = max(2.0, float(pose_count.max()))
    lighting = {"ambient": 0.75, "diffuse": 0.55, "specular": 0.05, "roughness": 0.9}
    n_seen = int((folder.pose_count > 0).sum())
    if (~unseen).any():
        fig.add_trace(_mesh_trace(
            display, ~unseen, name=f"structure: poses per face ({n_seen} faces)",
            legendgroup="structure", showlegend=True, intensity=display.values["pose_count"][~unseen].astype(np.float32),
            intensitymode="cell", colorscale=POSE_COLORSCALE, cmin=1.0, cmax=cmax, flatshading=True,
            lighting=lighting, hovertemplate="structure<br>%{x:.1f}, %{y:.1f}, %{z:.1f} m<extra></extra>",
            colorbar={"title": {"text": "poses seeing face"}, "x": 1.0, "len": 0.6}))
    n_unseen = int((folder.pose_count == 0).sum())
    if unseen.any():
        fig.add_trace(_mesh_trace(
            display, unseen, name=f"faces no pose sees ({n_unseen})", legendgroup="unseen",
            showlegend=True, color=NEVER_SEEN_COLOUR, flatshading=True, lighting=lighting,
            hovertemplate="no pose sees this face<br>%{x:.1f}, %{y:.1f}, %{z:.1f} m<extra></extra>"))
    focus = folder.face_weight >= 2
    if focus.any():
        e = _outline_edges(folder.target_faces, focus)
        seg = _segments(folder.target_vertices_m[e[:, 0]], folder.target_vertices_m[e[:, 1]])
        fig.add_trace(go.Scatter3d(
            x=seg[:, 0], y=seg[:, 1], z=seg[:, 2], mode="lines", line={"color": FOCUS_COLOUR, "width": 5},
            name=f"focused zones, weight >= 2 ({int(focus.sum())} faces)", legendgroup="focus",
            hoverinfo="skip"))
    if len(folder.obstacle_faces):
        obst = cluster_decimate(folder.obstacle_vertices_m, folder.obstacle_faces, None,
                                max(1000, max_display_faces // 5))
        fig.add_trace(_mesh_trace(obst, None, name="obstacles and ground", legendgroup="obstacles",
                                  showlegend=True, color=OBSTACLE_COLOUR, opacity=0.25, flatshading=True,
                                  hoverinfo="skip"))
    zones = list(folder.plan.get("no_fly_zones") or [])
    zv, zf, zedges = _zone_geometry(zones)
    if len(zf):
        fig.add_trace(go.Mesh3d(
            x=zv[:, 0], y=zv[:, 1], z=zv[:, 2], i=zf[:, 0], j=zf[:, 1], k=zf[:, 2], color=NFZ_COLOUR,
            opacity=0.22, flatshading=True, name=f"no-fly zones ({len(zones)})", legendgroup="nfz",
            showlegend=True, hovertemplate="no-fly zone<extra></extra>"))
        fig.add_trace(go.Scatter3d(
            x=zedges[:, 0], y=zedges[:, 1], z=zedges[:, 2], mode="lines",
            line={"color": NFZ_COLOUR, "width": 3}, name="no-fly zone edges", legendgroup="nfz",
            showlegend=False, hoverinfo="skip"))
    path = folder.path_m
    if len(path):
        dist = path_distance_m(path)
        shares = [(so.index, so.path_start, so.path_end) for so in folder.sorties] or [(1, 0, len(path) - 1)]
        n_sorties = len(shares)
        flown = np.zeros(len(path), bool)
        for idx, a, b in shares:
            colour = SORTIE_COLOURS[(idx - 1) % len(SORTIE_COLOURS)] if n_sorties > 1 else PATH_COLOUR
            seg = path[a:b + 1]
            flown[a:b + 1] = True
            name = (f"inspection path ({dist[-1]:.1f} m)" if n_sorties == 1 else
                    f"sortie {idx} of {n_sorties}: path points {a}..{b} ({dist[b] - dist[a]:.1f} m)")
            fig.add_trace(go.Scatter3d(
                x=seg[:, 0], y=seg[:, 1], z=seg[:, 2], mode="lines", line={"color": colour, "width": 5},
                name=name, legendgroup=f"sortie{idx}" if n_sorties > 1 else "path",
                customdata=np.column_stack([np.arange(a, b + 1), dist[a:b + 1]]),
                hovertemplate=f"sortie {idx}<br>path point %{{customdata[0]}}<br>%{{x:.1f}}, %{{y:.1f}}, %{{z:.1f}} m"
                              "<br>%{customdata[1]:.1f} m along the path<extra></extra>"))
        gaps = [(shares[k][2], shares[k + 1][1]) for k in range(n_sorties - 1) if shares[k + 1][1] > shares[k][2]]
        if gaps:
            pts = np.concatenate([np.vstack([path[a:b + 1], np.full((1, 3), np.nan)]) for a, b in gaps])
            fig.add_trace(go.Scatter3d(
                x=pts[:, 0], y=pts[:, 1], z=pts[:, 2], mode="lines",
                line={"color": UNFLOWN_COLOUR, "width": 2, "dash": "dot"},
                name="path between sorties (not flown)", legendgroup="unflown", hoverinfo="skip"))
    for so in folder.sorties:
        legs = [leg for leg in (so.outbound_m, so.return_m) if len(leg)]
        if not legs:
            continue
        colour = (SORTIE_COLOURS[(so.index - 1) % len(SORTIE_COLOURS)] if len(folder.sorties) > 1
                  else TRANSIT_COLOUR)
        pts = np.concatenate([np.vstack([leg, np.full((1, 3), np.nan)]) for leg in legs])
        fig.add_trace(go.Scatter3d(
            x=pts[:, 0], y=pts[:, 1], z=pts[:, 2], mode="lines",
            line={"color": colour, "width": 4, "dash": "dash"},
            name=(f"sortie {so.index} transits (out and back)" if len(folder.sorties) > 1
                  else "transit legs (out and back)"),
            legendgroup=f"sortie{so.index}" if len(folder.sorties) > 1 else "transit",
            showlegend=len(folder.sorties) == 1,      # with several sorties, the sortie's path entry toggles both
            hovertemplate=f"sortie {so.index} transit<br>%{{x:.1f}}, %{{y:.1f}}, %{{z:.1f}} m<extra></extra>"))
    # the takeoff and every launch point a sortie flies from ([[takeoff]] with several points)
    t = np.unique(np.vstack([np.asarray(folder.takeoff_m, float)[None]]
                            + [np.asarray(so.outbound_m, float)[:1] for so in folder.sorties]), axis=0).T
    fig.add_trace(go.Scatter3d(
        x=t[0], y=t[1], z=t[2], mode="markers",
        marker={"symbol": "diamond", "size": 9, "color": "#000000"}, name="takeoff / landing",
        legendgroup="takeoff", hovertemplate="takeoff<br>%{x:.1f}, %{y:.1f}, %{z:.1f} m<extra></extra>"))
    if folder.n_poses:
        ext = float(np.ptp(folder.target_vertices_m, axis=0).max())
        depth = float(np.clip(0.006 * ext, 0.3, 0.8))
        seg = _frustums(folder.pose_position_m, folder.pose_direction, depth, _fov_deg(folder.plan) / 2)
        fig.add_trace(go.Scatter3d(
            x=seg[:, 0], y=seg[:, 1], z=seg[:, 2], mode="lines", line={"color": POSE_COLOUR, "width": 2},
            name=f"camera poses ({folder.n_poses})", legendgroup="poses", hoverinfo="skip"))
        fig.add_trace(_viewpoint_trace(folder))
    fig.update_layout(
        title={"text": html.escape(title or folder.site_name)},
        font={"family": _FONT, "size": 13},
        height=820,
        margin={"l": 0, "r": 0, "t": 40, "b": 0},
        legend={"itemsizing": "constant", "x": 0.0, "y": 1.0, "bgcolor": "rgba(255,255,255,0.8)"},
        scene={"aspectmode": "data", "xaxis": {"title": {"text": "x (m)"}},
               "yaxis": {"title": {"text": "y (m)"}}, "zaxis": {"title": {"text": "z (m)"}},
               "camera": {"eye": {"x": -1.1, "y": -1.9, "z": 1.0}}},
        uirevision="report",
    )
    return fig


def _viewpoint_trace(folder: OutputFolder) -> go.Scatter3d:
    vps, first = np.unique(folder.pose_path_index, return_index=True)
    texts = []
    for order, (k, q0) in enumerate(zip(vps, first)):
        qs = np.flatnonzero(folder.pose_path_index == k)
        p = folder.pose_position_m[q0]
        lines = [f"viewpoint {order} (path point {k})",
                 f"x {p[0]:.2f}, y {p[1]:.2f}, z {p[2]:.2f} m", f"{len(qs)} pose(s):"]
        for q in qs[:8]:
            n_faces = int(folder.pose_face_indptr[q + 1] - folder.pose_face_indptr[q])
            lines.append(f"  pose {q}: pitch {folder.pose_pitch_deg[q]:.1f}°, yaw {folder.pose_yaw_north_deg[q]:.1f}° "
                         f"(north), {folder.pose_yaw_local_deg[q]:.1f}° (local), {n_faces} faces")
        if len(qs) > 8:
            lines.append(f"  ... {len(qs) - 8} more")
        texts.append("<br>".join(lines))
    pos = folder.pose_position_m[first]
    return go.Scatter3d(
        x=pos[:, 0], y=pos[:, 1], z=pos[:, 2], mode="markers",
        marker={"size": 4, "color": PATH_COLOUR, "line": {"color": "#ffffff", "width": 1}},
        name=f"viewpoints ({len(vps)}; hover for poses)", legendgroup="viewpoints",
        text=texts, hovertemplate="%{text}<extra></extra>")


def _pct(v: Any) -> str:
    return f"{100.0 * v:.2f} %" if isinstance(v, (int, float)) else "n/a"


def _metres(v: Any) -> str:
    return f"{v:.1f} m" if isinstance(v, (int, float)) else "n/a"


def _sortie_summary(folder: OutputFolder) -> str:
    parts = []
    for so in folder.sorties:
        t = f"{so.time_s / 60:.1f} min" if math.isfinite(so.time_s) else "? min"
        share = f", {so.battery_share * 100:.0f} % of a battery" if math.isfinite(so.battery_share) else ""
        parts.append(f"{so.index}: {t}{share}, {_metres(so.length_m)}, {so.items} items, {so.photos} photos")
    return f"{len(folder.sorties)} — " + "; ".join(parts) if parts else "none"


def _summary_rows(folder: OutputFolder) -> list[tuple[str, str]]:
    plan = folder.plan
    cov = plan.get("coverage") or {}
    lengths = plan.get("lengths_m") or {}
    summary = plan.get("summary") or {}
    n_vp = summary.get("n_viewpoints", len(np.unique(folder.pose_path_index)))
    n_poses = summary.get("n_poses", folder.n_poses)
    ft = estimated_flight_time(plan)
    if ft.seconds is None:
        flight = ft.source
    else:
        flight = f"{ft.seconds / 60:.1f} min ({ft.seconds:.0f} s), {ft.source}"
    speed = ((plan.get("settings") or {}).get("mission") or {}).get("cruise_speed_m_s")
    target = f"{_pct(cov.get('target'))} ({cov.get('target_mode', '?')}"
    if cov.get("target_mode") == "relative":
        target += f", {_pct(cov.get('target_absolute'))} absolute"
    target += ")"
    return [
        ("site", str(folder.site_name)),
        ("method", str(plan.get("method", "?"))),
        ("seed", str(plan.get("seed", "?"))),
        ("interrupted", "YES: the optimiser was stopped early (Ctrl-C); this plan is the best so far"
         if plan.get("interrupted") else "no"),
        ("coverage achieved (Eq. 2, path points)", _pct(cov.get("achieved"))),
        ("coverage achieved by the poses", _pct(cov.get("achieved_by_poses"))),
        ("coverage target", target),
        ("coverage achievable", _pct(cov.get("achievable"))),
        ("inspection path length", _metres(lengths.get("inspection"))),
        ("total flown length (sorties with their transits)", _metres(lengths.get("total"))),
        ("sorties", _sortie_summary(folder)),
        ("viewpoints / camera poses", f"{n_vp} / {n_poses}"),
        ("estimated flight time" + (f" at {speed:g} m/s" if isinstance(speed, (int, float)) else ""),
         flight),
        ("target faces", f"{folder.n_faces} ({float(folder.face_area_m2.sum()):.1f} m²), "
                         f"{int((folder.pose_count == 0).sum())} seen by no pose, "
                         f"{len(folder.never_visible)} never visible"),
        ("package version", str(plan.get("package_version", "?"))),
        ("site file", str(plan.get("site_file") or "built from defaults")),
    ]


def _plots_current(out_dir: Path) -> bool:
    plan_mtime = (out_dir / "plan.json").stat().st_mtime
    for name in PLOT_FILES:
        p = out_dir / name
        if not p.is_file() or p.stat().st_mtime < plan_mtime:
            return False
    return True


_CSS = f"""
body {{ font-family: {_FONT}; margin: 0; color: #1a1a1a; background: #ffffff; }}
header {{ padding: 14px 22px 6px 22px; }}
h1 {{ font-size: 22px; margin: 0 0 8px 0; }}
.summary {{ display: grid; grid-template-columns: repeat(auto-fill, minmax(430px, 1fr));
            gap: 3px 28px; font-size: 14px; margin: 0; }}
.summary div {{ display: flex; gap: 8px; }}
.summary dt {{ font-weight: 600; white-space: nowrap; }}
.summary dd {{ margin: 0; }}
.warn {{ color: #b00020; font-weight: 700; }}
.note {{ font-size: 13px; color: #555; margin: 6px 0; }}
section.plots {{ padding: 10px 22px 30px 22px; }}
section.plots figure {{ margin: 18px 0; }}
section.plots img {{ max-width: 100%; height: auto; border: 1px solid #ddd; }}
figcaption {{ font-size: 14px; color: #333; }}
"""

_CAPTIONS = {
    "convergence.png": "Optimiser convergence: best inspection path length and its coverage per generation.",
    "cumulative_coverage.png": "Coverage reached by the poses taken so far, against distance flown along the path.",
    "viewpoint_coverage.png": "Each viewpoint's own coverage and the share only it sees.",
    "heatmap.png": "Face-visit heatmap: distinct path points that see each face (magenta: none).",
}


def write_report(out_dir: Path, *, title: str | None = None, max_display_faces: int = 150_000) -> Path:
    """Write ``out_dir/report.html``: a self-contained interactive report of a planner output folder.

    The PNG plots of :func:`missionplan.report.plots.write_plots` are embedded; they
    are (re)written first when missing or older than ``plan.json``.

    Parameters
    ----------
    out_dir : Path
        Folder holding ``plan.json`` and ``scene.npz`` (docs/outputs.md).
    title : str, optional
        Page title; defaults to "Inspection plan: <site name>".
    max_display_faces : int
        Face budget of the 3-D structure (display only; larger models are decimated).

    Returns
    -------
    Path
        The report file.

    Raises
    ------
    PlanFileError
        When the folder does not follow docs/outputs.md.
    ConfigError
        When ``max_display_faces`` < 1.
    """
    out_dir = Path(out_dir)
    if max_display_faces < 1:
        raise ConfigError(f"max_display_faces must be >= 1, got {max_display_faces}")
    folder = load_output(out_dir)
    if not _plots_current(out_dir):
        write_plots(out_dir)
    page_title = title or f"Inspection plan: {folder.site_name}"
    fig = build_figure(folder, max_display_faces=max_display_faces, title=page_title)
    plot_div = pio.to_html(
        fig, include_plotlyjs=True, full_html=False, include_mathjax=False, div_id="scene3d",
        config={"displaylogo": False, "responsive": True, "showSendToCloud": False, "scrollZoom": True},
    )
    rows = []
    for key, value in _summary_rows(folder):
        cls = ' class="warn"' if key == "interrupted" and folder.plan.get("interrupted") else ""
        rows.append(f"<div><dt>{html.escape(key)}:</dt><dd{cls}>{html.escape(value)}</dd></div>")
    figures = []
    for name in PLOT_FILES:
        data = base64.b64encode((out_dir / name).read_bytes()).decode("ascii")
        figures.append(
            f'<figure><img alt="{html.escape(name)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{html.escape(_CAPTIONS.get(name, name))}</figcaption></figure>")
    n_disp = "" if folder.n_faces <= max_display_faces else (
        f'<p class="note">The 3-D view shows the structure decimated to at most {max_display_faces} faces '
        f"(of {folder.n_faces}) for display; colours are area-weighted means. The plan used the full mesh.</p>")
    page = f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{html.escape(page_title)}</title>
<style>{_CSS}</style>
</head>
<body>
<header>
<h1>{html.escape(page_title)}</h1>
<dl class="summary">
{chr(10).join(rows)}
</dl>
<p class="note">Click legend entries to hide or show layers; hover a viewpoint (blue dot) for its poses.
Faces in magenta are seen by no camera pose.</p>
{n_disp}
</header>
<main>
{plot_div}
</main>
<section class="plots">
{chr(10).join(figures)}
</section>
</body>
</html>
"""
    out = out_dir / REPORT_FILE
    write_text_atomic(out, page)
    log.info("wrote %s (%.1f MB)", out, out.stat().st_size / 1e6)
    return out
