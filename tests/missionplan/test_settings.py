"""The generic TOML-table <-> frozen-dataclass conversion."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import pytest

from missionplan.errors import ConfigError
from missionplan.settings import from_table, parse_value, to_table


@dataclass(frozen=True, kw_only=True, slots=True)
class Inner:
    depth_m: float = 1.0


@dataclass(frozen=True, kw_only=True, slots=True)
class Toy:
    interval_m: float = 1.0
    count: int = 3
    flag: bool = False
    mode: Literal["cone", "rect"] = "cone"
    point_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    names: tuple[str, ...] = ()
    limit: float | None = None
    inner: Inner = field(default_factory=Inner)

    def __post_init__(self) -> None:
        if self.interval_m <= 0:
            raise ConfigError(f"toy.interval_m: {self.interval_m} must be > 0")


def test_from_table__defaults_and_values() -> None:
    t = from_table(Toy, {"interval_m": 2, "count": 4, "flag": True, "mode": "RECT", "point_m": [1, 2, 3],
                         "names": ["a"], "limit": 5, "inner": {"depth_m": 3}}, "toy")
    assert t.interval_m == 2.0 and isinstance(t.interval_m, float)
    assert t.mode == "rect"
    assert t.point_m == (1.0, 2.0, 3.0)
    assert t.inner.depth_m == 3.0
    assert from_table(Toy, {}, "toy") == Toy()


def test_from_table__unknown_key_named_with_hint() -> None:
    with pytest.raises(ConfigError, match=r"unknown key 'toy.intervl_m'.*did you mean 'toy.interval_m'"):
        from_table(Toy, {"intervl_m": 1.0}, "toy")


def test_from_table__nested_unknown_key() -> None:
    with pytest.raises(ConfigError, match=r"toy.inner.dpth_m"):
        from_table(Toy, {"inner": {"dpth_m": 1.0}}, "toy")


@pytest.mark.parametrize(
    "table, pattern",
    [
        ({"interval_m": "x"}, r"toy.interval_m: expected a number"),
        ({"interval_m": -1.0}, r"toy.interval_m: -1.0 must be > 0"),
        ({"count": 1.5}, r"toy.count: expected an integer"),
        ({"flag": 1}, r"toy.flag: expected true or false"),
        ({"mode": "sphere"}, r"toy.mode: 'sphere' is not one of 'cone', 'rect'"),
        ({"point_m": [1, 2]}, r"toy.point_m: expected 3 values"),
        ({"interval_m": float("nan")}, r"finite"),
    ],
)
def test_from_table__bad_values_named(table: dict, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        from_table(Toy, table, "toy")


def test_to_table__round_trip() -> None:
    t = Toy(interval_m=0.5, names=("x", "y"), inner=Inner(depth_m=2.0))
    assert from_table(Toy, to_table(t), "toy") == t


def test_parse_value__toml_and_bare_words() -> None:
    assert parse_value("1.5") == 1.5
    assert parse_value("true") is True
    assert parse_value("[1, 2, 0]") == [1, 2, 0]
    assert parse_value("ga") == "ga"
    assert parse_value('"px4"') == "px4"
