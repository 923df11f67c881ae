"""Inputs that look fine to their user: the command line reads them as such, or says at once what to change.

A site file and a mesh saved with a UTF-8 byte-order mark (Windows editors write one) give the
same result as without it; a model in map coordinates (a UTM export, 1e5 m and more from the local
origin) is refused before any work, naming ``model.translate_m`` and the value to give it.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from e2e_util import TINY_BOXES, assert_unchanged, assert_user_error, describe, run_cli, snapshot, tiny_site

BOM = b"\xef\xbb\xbf"


def test_check__site_and_obj_with_a_byte_order_mark_read_as_without(tmp_path: Path) -> None:
    plain = tiny_site(tmp_path / "plain")
    marked = tiny_site(tmp_path / "bom")
    for p in (marked, marked.parent / "tiny.obj"):
        text = p.read_bytes()
        if p.suffix == ".obj":      # the mark right before the first vertex (trimesh wrote a comment line first)
            text = b"".join(ln for ln in text.splitlines(keepends=True) if not ln.startswith(b"#"))
        p.write_bytes(BOM + text)
    assert (marked.parent / "tiny.obj").read_bytes()[:5] == BOM + b"v "
    out = {}
    for name, site in (("plain", plain), ("bom", marked)):
        proc = run_cli(["check", site, "-q", "--out", "chk"], cwd=site.parent)
        assert proc.returncode == 0, describe(proc)
        rep = json.loads((site.parent / "chk" / "check.json").read_text())
        out[name] = {k: rep[k] for k in ("faces", "area_m2", "grid_points", "free_viewpoints", "visible_pairs",
                                         "achievable_coverage")}
    assert out["bom"] == out["plain"]


def test_plan__a_model_in_utm_coordinates_is_refused_before_any_work(tmp_path: Path) -> None:
    boxes = [((c[0] + 500_000.0, c[1] + 5_000_000.0, c[2]), s) for c, s in TINY_BOXES]
    site = tiny_site(tmp_path, boxes=boxes, extra={"takeoff": {"position_m": [499_994.0, 5_000_000.0, 0.0]}})
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "mine.txt").write_text("keep\n")
    before = snapshot(tmp_path / "out")
    t0 = time.monotonic()
    proc = run_cli(["plan", site, "--out", "out", "-q"], cwd=tmp_path)
    took = time.monotonic() - t0
    # it once planned for 20 s and failed on the takeoff distance of the mission (2.43 m > 0.5 m)
    line = assert_user_error(proc, r"tiny\.obj lies [\d,]+ m from the local origin", r"map projection",
                             r"model\.translate_m = \[-50000\d\.\d, -500000\d\.\d, 0\]", r"geo\.lat_deg")
    assert_unchanged(before, tmp_path / "out")
    assert took < 60, f"refused after {took:.0f} s ({line})"
    # the named translation (and the takeoff moved with it) plans
    shift = [float(x) for x in line.split("translate_m = [")[1].split("]")[0].split(",")]
    moved = tiny_site(tmp_path / "moved", boxes=boxes, extra={
        "model": {"translate_m": shift},
        "takeoff": {"position_m": [499_994.0 + shift[0], 5_000_000.0 + shift[1], 0.0]}})
    proc = run_cli(["check", moved, "-q", "--out", "chk"], cwd=moved.parent)
    assert proc.returncode == 0, describe(proc)
    assert np.isfinite(json.loads((moved.parent / "chk" / "check.json").read_text())["achievable_coverage"])
