"""plan.json reading: the checked dict, whatever an editor added in front of it."""

from __future__ import annotations

import json
from pathlib import Path

from missionplan.planning.planfile import FORMAT, FORMAT_VERSION, read_plan_dict


def test_read_plan_dict__a_byte_order_mark_is_skipped(tmp_path: Path) -> None:
    d = {"format": FORMAT, "format_version": FORMAT_VERSION, "path": {}, "poses": [], "sorties": [], "takeoff": {},
         "anchor": {}, "settings": {}, "site_name": "Brücke"}
    (tmp_path / "plan.json").write_bytes(b"\xef\xbb\xbf" + json.dumps(d, ensure_ascii=False).encode("utf-8"))
    assert read_plan_dict(tmp_path) == d
