"""Every site-file key is documented: in examples/bridge.toml and in the README table.

The keys are discovered from the config dataclasses by introspection
(:func:`dataclasses.fields`, recursively from :class:`missionplan.site.SiteConfig`),
so a field added to any stage config without documentation fails here.
"""

from __future__ import annotations

import dataclasses
import importlib
import re
import sys
import tomllib
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from paths import EXAMPLES, ROOT

from missionplan.cli import main as cli_main
from missionplan.settings import to_table
from missionplan.site import SiteConfig, load_site
from missionplan.space.zones import BoxZone, PrismZone

BRIDGE = EXAMPLES / "bridge.toml"
README = ROOT / "README.md"
START, END = "<!-- site-table:start -->", "<!-- site-table:end -->"

#: Config fields that are not site keys: derived from another table (site.py refuses them).
DERIVED = {
    "visibility.pitch_min_deg": "camera.pitch_min_deg",
    "visibility.pitch_max_deg": "camera.pitch_max_deg",
    "mission.min_height_m": "grid.min_height_m",
    "mission.pitch_min_deg": "camera.pitch_min_deg",
    "mission.pitch_max_deg": "camera.pitch_max_deg",
}
#: SiteConfig fields that load_site fills in (where the file is), not keys of the file; ``more_takeoffs`` holds
#: the second and later ``[[takeoff]]`` tables, whose keys are the [takeoff] keys documented once.
NOT_KEYS = {"base_dir", "source_path", "more_takeoffs"}
#: Arrays of tables whose element type is not a dataclass: the zone kinds of zones.zone_from_dict.
ZONE_KINDS = {"box": BoxZone, "prism": PrismZone}

REQUIRED = object()  # a key without a default


@dataclass(frozen=True)
class Key:
    """One documented site-file key."""

    section: str  # TOML table holding it ("" = top level, "model.bridge", "obstacles", ...)
    name: str
    default: Any  # plain value (to_table), or REQUIRED
    in_array: bool  # inside an array of tables ([[obstacles]] ...), documented commented out

    @property
    def dotted(self) -> str:
        return f"{self.section}.{self.name}" if self.section else self.name

    @property
    def unset(self) -> bool:
        """Default None or empty: TOML cannot write it, so it is documented commented out."""
        return self.default is None or self.default == [] or self.default == ()


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return to_table(f.default)
    if f.default_factory is not dataclasses.MISSING:
        return to_table(f.default_factory())
    return REQUIRED


def _dataclass_arg(tp: Any) -> type | None:
    """The dataclass type of a field annotated ``SomeConfig`` or ``tuple[SomeConfig, ...]``."""
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return tp
    if typing.get_origin(tp) in (tuple, list):
        args = [a for a in typing.get_args(tp) if a is not Ellipsis]
        if len(args) == 1 and isinstance(args[0], type) and dataclasses.is_dataclass(args[0]):
            return args[0]
    return None


def _walk(cls: type, section: str, in_array: bool) -> list[Key]:
    hints = typing.get_type_hints(cls)
    keys: list[Key] = []
    for f in dataclasses.fields(cls):
        if not f.init or f.name in NOT_KEYS:
            continue
        dotted = f"{section}.{f.name}" if section else f.name
        if dotted in DERIVED:
            continue
        sub = _dataclass_arg(hints[f.name])
        if sub is not None:
            is_array = typing.get_origin(hints[f.name]) in (tuple, list)
            keys += _walk(sub, dotted, in_array or is_array)
        elif section == "" and f.name == "no_fly_zones":
            seen: dict[str, Key] = {"type": Key("no_fly_zones", "type", REQUIRED, True)}
            for zcls in ZONE_KINDS.values():
                for zf in dataclasses.fields(zcls):
                    seen.setdefault(zf.name, Key("no_fly_zones", zf.name, _default(zf), True))
            keys += list(seen.values())
        else:
            keys.append(Key(section, f.name, _default(f), in_array))
    return keys


KEYS = _walk(SiteConfig, "", False)
KEY_IDS = [k.dotted for k in KEYS]


# ---------------------------------------------------------------------------------------------
# examples/bridge.toml

_HEADER = re.compile(r"^\s*#?\s*\[\[?\s*([A-Za-z0-9_.]+)\s*\]\]?\s*(#.*)?$")
_COMMENTED_KEY = re.compile(r"^#\s*([A-Za-z_][A-Za-z0-9_]*)\s*=(.*)$")


def _commented_keys(text: str) -> dict[tuple[str, str], str]:
    """(section, key) -> TOML value text of every commented-out ``# key = value`` line.

    The section is the nearest table header above, real or commented out.
    """
    out: dict[tuple[str, str], str] = {}
    section = ""
    for line in text.splitlines():
        m = _HEADER.match(line)
        if m:
            section = m.group(1)
            continue
        m = _COMMENTED_KEY.match(line)
        if m:
            out.setdefault((section, m.group(1)), m.group(2).strip())
    return out


def _commented_arrays(text: str) -> dict[str, list[dict[str, Any]]]:
    """The commented-out ``# [[name]]`` blocks, uncommented and parsed with tomllib."""
    blocks: list[list[str]] = []
    current: list[str] | None = None
    for line in text.splitlines():
        if re.match(r"^#\s*\[\[\s*[A-Za-z0-9_.]+\s*\]\]\s*$", line):
            current = [re.sub(r"^#\s?", "", line)]
            blocks.append(current)
        elif current is not None and _COMMENTED_KEY.match(line):
            current.append(re.sub(r"^#\s?", "", line))
        else:
            current = None
    data: dict[str, list[dict[str, Any]]] = {}
    for block in blocks:
        for name, items in tomllib.loads("\n".join(block)).items():
            data.setdefault(name, []).extend(items)
    return data


def _lookup(data: dict[str, Any], dotted: str) -> Any:
    cur: Any = data
    for part in dotted.split("."):
        if not isinstance(cur, dict) or part not in cur:
            raise KeyError(dotted)
        cur = cur[part]
    return cur


@pytest.fixture(scope="module")
def bridge_text() -> str:
    return BRIDGE.read_text(encoding="utf-8")


@pytest.mark.parametrize("key", KEYS, ids=KEY_IDS)
def test_bridge_toml__documents_every_key(key: Key, bridge_text: str) -> None:
    data = tomllib.loads(bridge_text)
    commented = _commented_keys(bridge_text)
    if key.in_array or key.unset:
        assert (key.section, key.name) in commented, (
            f"{key.dotted} (default {key.default!r}) must appear commented out as '# {key.name} = ...' "
            f"under [{key.section or 'top level'}] in {BRIDGE.name}"
        )
        with pytest.raises(KeyError):  # an unset default cannot be written in TOML
            _lookup(data, key.dotted)
    else:
        try:
            value = _lookup(data, key.dotted)
        except KeyError:
            pytest.fail(f"{key.dotted} is missing from {BRIDGE.name} (default {key.default!r})")
        assert value == key.default, (
            f"{BRIDGE.name}: {key.dotted} = {value!r}, but the default is {key.default!r}"
        )


def test_bridge_toml__commented_keys_only_for_unset_defaults(bridge_text: str) -> None:
    by_key = {(k.section, k.name): k for k in KEYS}
    for (section, name), _ in _commented_keys(bridge_text).items():
        key = by_key.get((section, name))
        assert key is not None, f"{BRIDGE.name}: commented '# {name} =' under [{section}] is not a site key"
        assert key.in_array or key.unset, (
            f"{BRIDGE.name}: {key.dotted} has the default {key.default!r}; write it as a real key, not a comment"
        )


def test_bridge_toml__commented_values_are_valid(bridge_text: str) -> None:
    """Uncommenting an unset key's example value gives a valid site file."""
    for (section, name), text in _commented_keys(bridge_text).items():
        dotted = f"{section}.{name}" if section else name
        if section in ("obstacles", "focus_zones", "no_fly_zones"):
            continue
        value = tomllib.loads(f"v = {text}")["v"]
        site = load_site(BRIDGE, {dotted: value})
        assert _lookup(site.to_dict(), dotted) == value, dotted


def test_bridge_toml__commented_array_examples_load(bridge_text: str) -> None:
    arrays = _commented_arrays(bridge_text)
    assert set(arrays) == {"obstacles", "focus_zones", "no_fly_zones"}
    kinds = sorted(z["type"] for z in arrays["no_fly_zones"])
    assert kinds == sorted(ZONE_KINDS), f"examples of both zone kinds are needed, found {kinds}"
    for zone in arrays["no_fly_zones"]:  # each example shows every key of its kind
        allowed = {"type"} | {f.name for f in dataclasses.fields(ZONE_KINDS[zone["type"]])}
        assert set(zone) == allowed, zone
    assert any(z.get("weight") == 2 for z in arrays["focus_zones"])
    base = tomllib.loads(bridge_text)
    site = SiteConfig.from_dict({**base, **arrays}, base_dir=EXAMPLES)
    assert len(site.obstacles) == len(arrays["obstacles"]) >= 1
    assert len(site.focus_zones) == len(arrays["focus_zones"]) >= 1
    assert len(site.no_fly_zones) == len(arrays["no_fly_zones"]) == 2
    # a focus zone on a pier: inside the built-in bridge's bounds and below the girder soffits
    fz = site.focus_zones[0]
    assert fz.max_m[2] < site.model.bridge.clearance_m
    assert 0.0 < fz.min_m[0] < sum(site.model.bridge.span_lengths_m)


def test_bridge_toml__plans_like_the_builtin_default() -> None:
    site = load_site(BRIDGE)
    default = load_site(None)
    assert site.model.is_builtin
    got, want = site.to_dict(), default.to_dict()
    assert set(got) == set(want)
    for table in want:
        assert got[table] == want[table], f"[{table}] differs from the built-in default"
    # the dataclasses themselves, table by table (base_dir / source_path differ by design)
    for f in dataclasses.fields(SiteConfig):
        if f.name not in NOT_KEYS:
            assert getattr(site, f.name) == getattr(default, f.name), f.name


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.name)
def test_examples__every_site_file_loads(path: Path) -> None:
    site = load_site(path)
    assert site.source_path == path.resolve()
    if not site.model.is_builtin:
        assert (site.base_dir / site.model.source).is_file(), f"{path.name}: model file {site.model.source} missing"
    for ob in site.obstacles:
        assert (site.base_dir / ob.source).is_file(), f"{path.name}: obstacle file {ob.source} missing"


# ---------------------------------------------------------------------------------------------
# README table


def _readme_section() -> str:
    text = README.read_text(encoding="utf-8")
    assert text.count(START) == 1 and text.count(END) == 1, "README.md needs the site-table markers once each"
    return text.split(START, 1)[1].split(END, 1)[0]


def _readme_rows() -> dict[str, list[str]]:
    """key -> [default, unit/range, meaning] cells of every table row whose first cell is a `key`."""
    rows: dict[str, list[str]] = {}
    for line in _readme_section().splitlines():
        if not line.startswith("|"):
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        m = re.fullmatch(r"`([A-Za-z0-9_.]+)`", cells[0])
        if not m:
            continue
        assert m.group(1) not in rows, f"README: {m.group(1)} has two rows"
        assert len(cells) == 4, f"README row of {m.group(1)} must have 4 cells: key | default | unit/range | meaning"
        rows[m.group(1)] = cells[1:]
    return rows


def test_readme__one_row_per_key() -> None:
    rows = _readme_rows()
    missing = [k for k in KEY_IDS if k not in rows]
    stale = [k for k in rows if k not in KEY_IDS]
    assert not missing, f"README site table lacks rows for: {missing}"
    assert not stale, f"README site table has rows for keys that do not exist: {stale}"


@pytest.mark.parametrize("key", KEYS, ids=KEY_IDS)
def test_readme__row_states_the_default(key: Key) -> None:
    rows = _readme_rows()
    if key.dotted not in rows:
        pytest.fail(f"README site table has no row for {key.dotted}")
    default, unit, meaning = rows[key.dotted]
    assert unit and meaning, f"README row of {key.dotted}: unit/range and meaning must not be empty"
    if key.default is REQUIRED:
        assert "required" in default.lower(), f"README: {key.dotted} has no default; say 'required'"
    elif key.unset:
        assert "unset" in default.lower(), f"README: {key.dotted} defaults to {key.default!r}; say 'unset'"
    else:
        m = re.search(r"`([^`]+)`", default)
        assert m, f"README: default cell of {key.dotted} must hold the TOML value in backticks"
        value = tomllib.loads(f"v = {m.group(1)}")["v"]
        assert value == key.default, f"README: {key.dotted} default {value!r}, the code says {key.default!r}"


def test_readme__rows_grouped_by_table() -> None:
    order = list(_readme_rows())
    sections = [k.rsplit(".", 1)[0] if "." in k else "" for k in order]
    seen: list[str] = []
    for s in sections:
        if not seen or seen[-1] != s:
            assert s not in seen, f"README: rows of [{s}] are not together"
            seen.append(s)


def _plan_help(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> str:
    monkeypatch.setenv("COLUMNS", "200")
    with pytest.raises(SystemExit) as exc:
        cli_main(["plan", "--help"])
    assert exc.value.code == 0
    return capsys.readouterr().out


def test_readme__explains_set_and_every_plan_shortcut(capsys: pytest.CaptureFixture[str],
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    section = _readme_section()
    assert "--set" in section and re.search(r"--set\s+`?[a-z_]+\.[a-z_]+=", section), \
        "README must show a --set table.key=value example"
    assert "TOML" in section, "README must say that --set values are TOML"
    entries: list[str] = []
    for line in _plan_help(capsys, monkeypatch).splitlines():
        if re.match(r"^  -", line):
            entries.append(line)
        elif entries and line.startswith("    "):
            entries[-1] += " " + line.strip()
    shortcuts: dict[str, str] = {}
    for entry in entries:
        opt = re.match(r"^\s*(?:-\w, )?(--[a-z][a-z-]*)", entry)
        m = re.search(r"\(([a-z_]+(?:\.[a-z_]+)+)\)", entry) or re.search(r"same as --set ([a-z_.]+)=", entry)
        if opt and m and opt.group(1) != "--set":
            shortcuts[opt.group(1)] = m.group(1)
    assert len(shortcuts) >= 5, f"could not read the shortcuts from `missionplan plan --help`: {entries}"
    for opt, key in shortcuts.items():
        assert key in KEY_IDS, f"`missionplan plan {opt}` refers to {key}, which is not a site key"
        assert f"`{opt}`" in section, f"README site section must name the `{opt}` shortcut (= {key})"
