"""report.html: self-contained (nothing fetched from the network), holds the data, stays small."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from _report_helpers import edit_plan
from missionplan.errors import ConfigError
from missionplan.report import REPORT_FILE, build_figure, cluster_decimate, load_output, write_all, write_report

# constructs through which a browser would fetch something by itself
FETCHING = [
    re.compile(r"<script[^>]*\bsrc\s*=", re.I),
    re.compile(r"<link\b[^>]*\bhref\s*=", re.I),
    re.compile(r"<(?:img|iframe|source|video|audio|embed|object)\b[^>]*\b(?:src|data)\s*=\s*[\"']?(?:https?:)?//", re.I),
    re.compile(r"@import", re.I),
    re.compile(r"url\(\s*[\"']?(?:https?:)?//", re.I),
    re.compile(r"fetch\(\s*[\"'`](?:https?:)?//", re.I),
    re.compile(r"\.src\s*=\s*[\"'](?:https?:)?//", re.I),
]


def test_report__no_network_references(small_report: Path) -> None:
    text = (small_report / REPORT_FILE).read_text(encoding="utf-8")
    for pattern in FETCHING:
        hits = [m.group(0)[:80] for m in pattern.finditer(text)]
        assert not hits, f"report.html would fetch: {hits[:3]}"
    assert re.search(r"<script>/\*\*\s*\* plotly\.js v\d", text)  # plotly.js is inlined


def test_report__contains_plotly_data_and_summary(small_report: Path) -> None:
    text = (small_report / REPORT_FILE).read_text(encoding="utf-8")
    plan = json.loads((small_report / "plan.json").read_text())
    assert "Plotly.newPlot" in text and len(text) > 3_000_000  # plotly.js itself is inlined
    assert text.count('"type":"mesh3d"') >= 3 and '"bdata"' in text
    for name in ("structure: poses per face", "faces no pose sees", "focused zones", "obstacles and ground",
                 "no-fly zones", "inspection path", "transit legs", "takeoff", "camera poses", "viewpoints"):
        assert name in text, name
    assert plan["site_name"] in text
    assert f"{100 * plan['coverage']['achieved']:.2f} %" in text
    assert f"{plan['lengths_m']['inspection']:.1f} m" in text
    assert f"{len(plan['poses'])}" in text and "summary.estimated_flight_time_s" in text
    assert len(re.findall(r'<img alt="[a-z_]+\.png" src="data:image/png;base64,', text)) == 4


def test_report__flight_time_computed_when_summary_lacks_it(small_output: Path) -> None:
    plan = json.loads((small_output / "plan.json").read_text())
    del plan["summary"]["estimated_flight_time_s"]
    edit_plan(small_output, summary=plan["summary"], interrupted=True)
    text = write_report(small_output).read_text(encoding="utf-8")
    assert "computed: inspection / hover_speed_m_s" in text
    assert "YES: the optimiser was stopped early" in text


def test_report__writes_plots_when_missing_and_leaves_no_temp(small_output: Path) -> None:
    out = write_report(small_output, title="My <bridge>")
    assert out == small_output / REPORT_FILE
    assert all((small_output / n).is_file() for n in ("convergence.png", "heatmap.png"))
    assert not list(small_output.glob(".*tmp"))
    text = out.read_text(encoding="utf-8")
    assert "My &lt;bridge&gt;" in text and "My <bridge>" not in text


def test_report__bad_face_budget(small_output: Path) -> None:
    with pytest.raises(ConfigError, match="max_display_faces must be >= 1, got 0"):
        write_report(small_output, max_display_faces=0)


def test_build_figure__one_trace_per_layer(small_output_src: Path) -> None:
    fig = build_figure(load_output(small_output_src))
    groups = [t.legendgroup for t in fig.data if t.showlegend is not False]
    assert len(groups) == len(set(groups)) >= 10
    nfz = [t for t in fig.data if t.legendgroup == "nfz"]
    assert len(nfz) == 2 and sum(t.showlegend is not False for t in nfz) == 1
    vp = next(t for t in fig.data if t.legendgroup == "viewpoints")
    assert "pitch" in vp.text[0] and "yaw" in vp.text[0] and "viewpoint 0" in vp.text[0]


def test_build_figure__decimated_display(small_output_src: Path) -> None:
    o = load_output(small_output_src)
    fig = build_figure(o, max_display_faces=1500)
    meshes = [t for t in fig.data if t.legendgroup in ("structure", "unseen")]
    n_shown = sum(len(t.i) for t in meshes)
    assert 300 < n_shown <= 1500 < o.n_faces


def test_cluster_decimate__within_budget_unchanged() -> None:
    v = np.random.default_rng(0).random((6, 3))
    f = np.array([[0, 1, 2], [3, 4, 5]])
    d = cluster_decimate(v, f, {"a": np.array([1.0, 2.0])}, 10)
    np.testing.assert_array_equal(d.faces, f)
    assert d.cell_m == 0.0 and list(d.values["a"]) == [1.0, 2.0]


def test_cluster_decimate__budget_and_values(report_fixture) -> None:
    mesh, weight = report_fixture.build_bridge(30.0, 3, 0.3)
    val = (mesh.triangles_center[:, 0] > 15).astype(float)  # one half 1, the other 0
    d = cluster_decimate(mesh.vertices, mesh.faces, {"half": val}, 5000)
    assert len(d.faces) <= 5000 < len(mesh.faces)
    assert d.faces.max() < len(d.vertices_m) and d.cell_m > 0
    h = d.values["half"]
    assert h.min() >= 0 and h.max() <= 1
    # values stay where they were: merged faces east of x = 16 m are all from the "1" half
    c = d.vertices_m[d.faces].mean(axis=1)
    assert np.all(h[c[:, 0] > 16.5] == 1.0) and np.all(h[c[:, 0] < 13.5] == 0.0)
    # the display surface keeps most of the area
    tri = d.vertices_m[d.faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    assert area > 0.7 * mesh.area


def test_cluster_decimate__bad_values() -> None:
    with pytest.raises(ConfigError, match="face value 'a' has 1 entries for 2 faces"):
        cluster_decimate(np.zeros((3, 3)), np.array([[0, 1, 2], [0, 2, 1]]), {"a": np.zeros(1)}, 1)


def test_report__large_model_under_30_mb(tmp_path: Path, report_fixture) -> None:
    """~85k faces of ~0.125 m2: a 130 m, five-span, 26 m wide box girder."""
    out = report_fixture.build_output_folder(tmp_path, length_m=130.0, n_spans=5, cell_m=0.5, deck_width_m=26.0)
    o = load_output(out)
    assert 80_000 < o.n_faces < 100_000
    paths = write_all(out)
    size = paths[-1].stat().st_size
    assert size < 30e6, f"report.html is {size / 1e6:.1f} MB"
