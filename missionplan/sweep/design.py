"""Sweep designs: which settings a sweep runs (the paper's Table 2, or a sweep TOML file).

A design names *parameters* (GA settings, the coverage target, the camera field
of view) and their *levels*:

* ``kind = "one_at_a_time"`` (the paper's Table 2): the baseline setting, plus
  for every parameter each level that differs from the baseline with every other
  parameter at its baseline value. The baseline appears once, not once per
  parameter.
* ``kind = "grid"``: every combination of the levels (the Cartesian product).

The baseline is the site's own resolved values (the paper preset by default,
see :mod:`missionplan.sweep.command`), with the design's ``[baseline]`` table
and the ``--generations`` override on top. Every setting is built through the
stage configs' own validation (:class:`~missionplan.optimise.ga.config.GAConfig`,
:class:`~missionplan.site.CoverageConfig`, :class:`~missionplan.visibility.camera.CameraConfig`),
so an out-of-range level is refused with their message before anything runs.

A design is sized before any setting is built: (settings x seeds) above
``max_runs`` (default :data:`DEFAULT_MAX_RUNS`) is refused with the count and
an estimate of its CPU time (:func:`check_size`), so a typo such as
``seeds = 1000000`` or a 10-level grid over 6 parameters (a million settings)
ends at once instead of filling memory for minutes.

Parameters that change the coverage problem itself (grid, visibility, model,
takeoff, zones, gimbal pitch limits) are refused: a sweep builds the problem
once. The field of view only changes the camera poses as long as the camera's
pitch limits are the full [-90, 90] (the paper's), so FOV levels with narrower
limits are refused too (their visibility matrices would differ).

Sweep TOML format (see ``examples/sweeps/ga_rates.toml``)::

    name = "ga-rates"            # optional, default: the file name without .toml
    kind = "one_at_a_time"       # or "grid"
    seeds = 10                   # repetitions per setting (--seeds overrides)
    max_runs = 10000             # optional: refuse a design of more (settings x seeds) runs than this
    generations = 500            # optional: GA generations of every setting (--generations overrides)
    plateau_tolerance = 0.01     # optional: see missionplan.sweep.runs.generations_to_plateau
    description = "free text"    # optional

    [baseline]                   # optional: values under every setting (else the site's)
    population = 250

    [parameters]                 # levels of each varied parameter, shown in this order
    ier = [0.5, 0.75, 1.0]
    ger = [0.05, 0.1, 0.2, 0.5]
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Mapping, Sequence

from missionplan.visibility.camera import CameraConfig, half_vertical_fov_deg
from missionplan.errors import ConfigError
from missionplan.optimise.ga.config import GAConfig
from missionplan.settings import from_table, to_table
from missionplan.site import CoverageConfig, SiteConfig

__all__ = [
    "Parameter",
    "PARAMETERS",
    "SweepDesign",
    "Setting",
    "TABLE2",
    "BUILTIN_DESIGNS",
    "load_design",
    "parameter",
    "resolve_settings",
    "repetition_seeds",
    "format_value",
    "check_size",
    "count_runs",
    "estimated_cpu_s",
    "DEFAULT_MAX_RUNS",
]

log = logging.getLogger(__name__)

DesignKind = Literal["one_at_a_time", "grid"]
_KINDS = ("one_at_a_time", "grid")

#: Most (settings x seeds) runs a design may have unless it sets ``max_runs``: Table 2 is 160,
#: and at about 15 CPU-s a run (below) 10,000 runs are some 40 CPU-hours.
DEFAULT_MAX_RUNS = 10_000
#: Largest ``max_runs`` accepted.
MAX_RUNS_LIMIT = 100_000_000

#: CPU seconds of one sweep run, for the size estimate: a part paid once per run (the initial
#: population and the camera poses, counted for every run) and a part per individual and generation.
#: Measured with the paper preset on the built-in reference bridge (population 250: 8.8 CPU-s at 10
#: generations, 9.2 at 40); larger models cost more, so the estimate is an order of magnitude.
RUN_CPU_S_FIXED = 8.7
RUN_CPU_S_PER_INDIVIDUAL_GENERATION = 5e-5


@dataclass(frozen=True, slots=True)
class Parameter:
    """A setting a sweep can vary.

    Attributes
    ----------
    name : str
        Short name, used in design files, result columns and labels (``"ier"``).
    table : str
        Site-file table it belongs to (``"optimizer.ga"``, ``"coverage"``, ``"camera"``).
    field : str
        Field of that table (``"ier"``, ``"target"``, ``"fov_deg"``).
    label : str
        Axis label for figures.
    """

    name: str
    table: str
    field: str
    label: str

    @property
    def key(self) -> str:
        """The site-file key (``optimizer.ga.ier``)."""
        return f"{self.table}.{self.field}"


_GA_LABELS = {
    "ier": "IER (individual evolution rate)",
    "ger": "GER (gene evolution rate)",
    "tournament": "tournament size",
    "rule_based_share": "rule-based share of the initial population",
    "population": "population",
    "generations": "generations",
}


def _registry() -> dict[str, Parameter]:
    reg: dict[str, Parameter] = {}
    for f in dataclasses.fields(GAConfig):
        reg[f.name] = Parameter(f.name, "optimizer.ga", f.name, _GA_LABELS.get(f.name, f.name.replace("_", " ")))
    reg["coverage"] = Parameter("coverage", "coverage", "target", "coverage target (share of the area)")
    reg["coverage_mode"] = Parameter("coverage_mode", "coverage", "mode", "coverage mode")
    reg["fov"] = Parameter("fov", "camera", "fov_deg", "camera FOV (deg, full cone)")
    reg["fov_h"] = Parameter("fov_h", "camera", "fov_h_deg", "camera horizontal FOV (deg)")
    reg["fov_v"] = Parameter("fov_v", "camera", "fov_v_deg", "camera vertical FOV (deg)")
    return reg


#: Every parameter a sweep can vary, by short name.
PARAMETERS: dict[str, Parameter] = _registry()

_BY_KEY = {p.key: p for p in PARAMETERS.values()}
_GEOMETRY_PREFIXES = ("model.", "grid.", "visibility.", "takeoff.", "obstacles", "focus_zones", "no_fly_zones",
                      "camera.pitch_min_deg", "camera.pitch_max_deg", "camera.model")


def parameter(name: str, where: str = "sweep design") -> Parameter:
    """The :class:`Parameter` called ``name`` (short name or site key such as ``optimizer.ga.ier``).

    Raises
    ------
    ConfigError
        A geometry setting (the sweep builds the coverage problem once) or an unknown name.
    """
    if name in PARAMETERS:
        return PARAMETERS[name]
    if name in _BY_KEY:
        return _BY_KEY[name]
    if name.startswith(_GEOMETRY_PREFIXES):
        raise ConfigError(
            f"{where}: '{name}' changes the coverage problem itself (the geometry), which a sweep builds once; "
            f"run one sweep per value, each into its own --out, e.g. missionplan sweep --set {name}=... --out DIR")
    import difflib

    close = difflib.get_close_matches(name, list(PARAMETERS), n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    raise ConfigError(f"{where}: unknown sweep parameter '{name}'{hint}; sweepable: {', '.join(PARAMETERS)} "
                      f"(or their site keys, e.g. optimizer.ga.ier, coverage.target, camera.fov_deg)")


def format_value(value: Any) -> str:
    """Short text of a level for labels (``0.5``, ``25``, ``"relative"``)."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:g}" if math.isfinite(value) else str(value)
    return str(value)


def _flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"optimizer": {"ga": {"ier": [..]}}}`` (unquoted dotted TOML keys) -> ``{"optimizer.ga.ier": [..]}``."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


@dataclass(frozen=True)
class SweepDesign:
    """Which settings a sweep runs.

    Attributes
    ----------
    name : str
        Design name (``"table2"`` or the TOML's ``name``).
    kind : {"one_at_a_time", "grid"}
    parameters : tuple of (str, tuple)
        Varied parameters (short names) with their levels, in display order.
    baseline : tuple of (str, value)
        Values under every setting, replacing the site's.
    seeds : int
        Repetitions per setting (>= 1).
    max_runs : int
        Most (settings x seeds) runs allowed, [1, 1e8]; a bigger design is refused
        before its settings are built (:func:`check_size`).
    generations : int or None
        GA generations of every setting; None keeps the site's.
    plateau_tolerance : float
        Relative tolerance of "generations to plateau" (in [0, 1)).
    description : str
    source : str
        ``"built-in"`` or the design file's path.
    """

    name: str
    kind: DesignKind
    parameters: tuple[tuple[str, tuple[Any, ...]], ...]
    baseline: tuple[tuple[str, Any], ...] = ()
    seeds: int = 10
    generations: int | None = None
    plateau_tolerance: float = 0.01
    description: str = ""
    source: str = "built-in"
    max_runs: int = DEFAULT_MAX_RUNS

    def __post_init__(self) -> None:
        where = f"sweep design '{self.name}'"
        if self.kind not in _KINDS:
            raise ConfigError(f"{where}: kind = {self.kind!r}; expected one of {', '.join(map(repr, _KINDS))}")
        if not self.parameters:
            raise ConfigError(f"{where}: [parameters] is empty; give at least one parameter with its levels")
        norm = []
        for name, levels in self.parameters:
            p = parameter(name, where)
            if not isinstance(levels, (list, tuple)) or len(levels) == 0:
                raise ConfigError(f"{where}: parameter '{name}' needs a non-empty array of levels, got {levels!r}")
            norm.append((p.name, tuple(levels)))
        names = [n for n, _ in norm]
        if len(set(names)) != len(names):
            raise ConfigError(f"{where}: a parameter is given twice in [parameters]: {names}")
        object.__setattr__(self, "parameters", tuple(norm))
        object.__setattr__(self, "baseline", tuple((parameter(k, where).name, v) for k, v in self.baseline))
        if isinstance(self.seeds, bool) or not isinstance(self.seeds, int) or self.seeds < 1:
            raise ConfigError(f"{where}: seeds = {self.seeds!r}; expected an integer >= 1")
        m = self.max_runs
        if isinstance(m, bool) or not isinstance(m, int) or not 1 <= m <= MAX_RUNS_LIMIT:
            raise ConfigError(f"{where}: max_runs = {m!r}; expected an integer in [1, {MAX_RUNS_LIMIT}]")
        # generations is checked by GAConfig when the settings are resolved (its message names the key)
        tol = self.plateau_tolerance
        if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not 0.0 <= tol < 1.0:
            raise ConfigError(f"{where}: plateau_tolerance = {tol!r}; expected a number in [0, 1) (0.01 = 1 %)")

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Short names of the varied parameters, in display order."""
        return tuple(n for n, _ in self.parameters)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, name: str, source: str) -> SweepDesign:
        """Build from a parsed sweep TOML (module notes); unknown keys raise :class:`ConfigError`."""
        known = {"name", "kind", "seeds", "max_runs", "generations", "plateau_tolerance", "description", "baseline",
                 "parameters"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"sweep design {source}: unknown key(s) {', '.join(unknown)}; "
                              f"known keys: {', '.join(sorted(known))}")
        params = data.get("parameters")
        if not isinstance(params, dict):
            raise ConfigError(f"sweep design {source}: needs a [parameters] table of levels, e.g. ier = [0.5, 0.75, 1.0]")
        base = data.get("baseline", {})
        if not isinstance(base, dict):
            raise ConfigError(f"sweep design {source}: [baseline] must be a table, got {base!r}")
        return cls(
            name=str(data.get("name", name)), kind=data.get("kind", "one_at_a_time"),
            parameters=tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in _flatten(params).items()),
            baseline=tuple(_flatten(base).items()), seeds=data.get("seeds", 10), generations=data.get("generations"),
            plateau_tolerance=data.get("plateau_tolerance", 0.01), description=str(data.get("description", "")),
            source=source, max_runs=data.get("max_runs", DEFAULT_MAX_RUNS))

    @classmethod
    def from_toml(cls, path: Path | str) -> SweepDesign:
        """Read a sweep TOML file."""
        p = Path(path)
        try:
            data = tomllib.loads(p.read_text(encoding="utf-8-sig"))   # a byte-order mark skipped
        except OSError as exc:
            raise ConfigError(f"sweep design {p} cannot be read: {exc}") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ConfigError(f"sweep design {p} is not valid TOML: {exc}") from None
        return cls.from_dict(data, name=p.stem, source=str(p))

    def with_overrides(self, *, seeds: int | None = None, generations: int | None = None,
                       max_runs: int | None = None) -> SweepDesign:
        """A copy with the command line's ``--seeds`` / ``--generations`` (and a ``max_runs``)."""
        if generations is not None and "generations" in self.parameter_names:
            raise ConfigError(f"--generations {generations}: design '{self.name}' varies generations itself")
        return dataclasses.replace(self, seeds=self.seeds if seeds is None else seeds,
                                   generations=self.generations if generations is None else generations,
                                   max_runs=self.max_runs if max_runs is None else max_runs)

    def to_dict(self) -> dict[str, Any]:
        """Plain values (stored in the results folder's sweep.json)."""
        return {"name": self.name, "kind": self.kind, "source": self.source, "description": self.description,
                "parameters": {n: list(v) for n, v in self.parameters}, "baseline": dict(self.baseline),
                "seeds": self.seeds, "max_runs": self.max_runs, "generations": self.generations,
                "plateau_tolerance": self.plateau_tolerance}


#: The paper's Table 2: one parameter at a time around the bold baseline (IER 0.75, GER 0.1,
#: tournament 25, rule-based share 0.5, population 250, coverage 95 %, FOV 90 deg; 500 generations
#: from the paper preset), ten repetitions per setting.
TABLE2 = SweepDesign(
    name="table2", kind="one_at_a_time",
    parameters=(
        ("ier", (0.5, 0.75, 1.0)),
        ("ger", (0.05, 0.1, 0.2, 0.5)),
        ("tournament", (12, 25, 50)),
        ("rule_based_share", (0.0, 0.5, 1.0)),
        ("population", (125, 250, 500)),
        ("coverage", (0.90, 0.95, 0.99)),
        ("fov", (60.0, 90.0, 120.0)),
    ),
    seeds=10,
    description="The paper's Table 2: one parameter at a time around the bold baseline, "
                "ten repetitions per setting.",
)

#: Designs known by name (``--design NAME``).
BUILTIN_DESIGNS: dict[str, SweepDesign] = {"table2": TABLE2}


def load_design(spec: str) -> SweepDesign:
    """A built-in design by name (``"table2"``) or a sweep TOML file by path.

    Raises
    ------
    ConfigError
        Neither a known name nor an existing file, or a bad file.
    """
    if spec in BUILTIN_DESIGNS:
        return BUILTIN_DESIGNS[spec]
    p = Path(spec)
    if p.is_file():
        return SweepDesign.from_toml(p)
    if p.suffix == ".toml" or "/" in spec:
        raise ConfigError(f"--design {spec}: no such sweep file")
    raise ConfigError(f"--design {spec!r}: unknown design; give one of {', '.join(sorted(BUILTIN_DESIGNS))} "
                      f"or the path of a sweep TOML file (format: examples/sweeps/ga_rates.toml)")


@dataclass(frozen=True, eq=False)
class Setting:
    """One setting of a sweep, fully resolved.

    Attributes
    ----------
    label : str
        ``"baseline"``, ``"ier=0.5"`` (one at a time) or ``"ier=0.5 ger=0.1"`` (grid).
    values : dict of str -> value
        Every design parameter's value in this setting (the baseline's where not varied).
    varied : tuple of str
        Parameters whose value differs from the baseline (empty for the baseline).
    ga, coverage, camera : GAConfig, CoverageConfig, CameraConfig
        The configs a run of this setting uses (the coverage target is made
        absolute against the problem's achievable share when the runs are made).
    """

    label: str
    values: dict[str, Any]
    varied: tuple[str, ...]
    ga: GAConfig
    coverage: CoverageConfig
    camera: CameraConfig

    @property
    def is_baseline(self) -> bool:
        """Whether every parameter is at its baseline value."""
        return not self.varied


def repetition_seeds(site_seed: int, n: int) -> list[int]:
    """Seeds of repetitions ``0 .. n-1``: ``site_seed + r``, the same for every setting.

    Common random numbers: repetition ``r`` of every setting starts from the
    same seed, and the seed of a row is the one ``missionplan plan --seed S``
    uses, so ``plan`` with a row's settings and seed gives that row's path.
    """
    return [int(site_seed) + r for r in range(int(n))]


def _visibility_pitch_range(camera: CameraConfig) -> tuple[float, float]:
    """Pitch range the visibility stage counts faces in (the gimbal limits widened by half the vertical FOV)."""
    h = half_vertical_fov_deg(camera)
    return max(-90.0, camera.pitch_min_deg - h), min(90.0, camera.pitch_max_deg + h)


def _build(site: SiteConfig, changes: Mapping[str, Any], where: str) -> tuple[GAConfig, CoverageConfig, CameraConfig]:
    tables = {"optimizer.ga": to_table(site.optimizer.ga), "coverage": to_table(site.coverage),
              "camera": to_table(site.camera)}
    for name, value in changes.items():
        p = PARAMETERS[name]
        tables[p.table][p.field] = value
    try:
        ga = from_table(GAConfig, tables["optimizer.ga"], "optimizer.ga")
        cov = from_table(CoverageConfig, tables["coverage"], "coverage")
        cam = from_table(CameraConfig, tables["camera"], "camera")
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return ga, cov, cam


def _value_of(p: Parameter, ga: GAConfig, cov: CoverageConfig, cam: CameraConfig) -> Any:
    obj = {"optimizer.ga": ga, "coverage": cov, "camera": cam}[p.table]
    return getattr(obj, p.field)


def _distinct(levels: Sequence[Any]) -> list[Any]:
    out: list[Any] = []
    for v in levels:
        if not any(v == w and isinstance(v, bool) == isinstance(w, bool) for w in out):
            out.append(v)
    return out


def _counts(design: SweepDesign, base_values: Mapping[str, Any]) -> dict[str, list[Any]]:
    """Each parameter's levels that add a setting: distinct, and (one at a time) not the baseline's value."""
    out = {}
    for name, levels in design.parameters:
        d = _distinct(levels)
        out[name] = [v for v in d if v != base_values[name]] if design.kind == "one_at_a_time" else d
    return out


def _mean_work(design: SweepDesign, levels: Mapping[str, list[Any]], pop: float, gens: float) -> float:
    """Mean population x generations over the settings (each setting's GA work is about their product)."""
    lp = [float(v) for v in levels.get("population", [])]
    lg = [float(v) for v in levels.get("generations", [])]
    if design.kind == "grid":
        return (sum(lp) / len(lp) if lp else pop) * (sum(lg) / len(lg) if lg else gens)
    others = 1 + sum(len(v) for k, v in levels.items() if k not in ("population", "generations"))
    total = pop * gens * others + sum(lp) * gens + pop * sum(lg)
    return total / (others + len(lp) + len(lg))


def _sizing(design: SweepDesign, site: SiteConfig) -> tuple[dict[str, list[Any]], GAConfig, int]:
    """(levels that add a setting per parameter, the baseline GA config, settings) without building settings."""
    ga, cov, cam = _build(site, _base_changes(design), f"sweep design '{design.name}', baseline")
    levels = _counts(design, {n: _value_of(PARAMETERS[n], ga, cov, cam) for n in design.parameter_names})
    sizes = [len(v) for v in levels.values()]
    return levels, ga, (1 + sum(sizes) if design.kind == "one_at_a_time" else math.prod(sizes))


def count_runs(design: SweepDesign, site: SiteConfig) -> tuple[int, int]:
    """(settings, settings x seeds) of ``design`` on ``site``, counted without building the settings.

    Levels repeated within a parameter, and (one at a time) levels equal to the baseline's
    value, add no setting, as in :func:`resolve_settings` (which may merge a few more: two
    levels of different parameters that resolve to the same configs).

    Raises
    ------
    ConfigError
        A baseline value the stage configs refuse.
    """
    n = _sizing(design, site)[2]
    return n, n * design.seeds


def estimated_cpu_s(design: SweepDesign, site: SiteConfig) -> float:
    """Rough CPU seconds of every run of ``design`` on ``site``: an order of magnitude (the constants
    :data:`RUN_CPU_S_FIXED` and :data:`RUN_CPU_S_PER_INDIVIDUAL_GENERATION` are the built-in bridge's)."""
    levels, ga, n = _sizing(design, site)
    work = _mean_work(design, levels, float(ga.population), float(ga.generations))
    return float(n * design.seeds) * (RUN_CPU_S_FIXED + RUN_CPU_S_PER_INDIVIDUAL_GENERATION * work)


def _cpu_text(seconds: float) -> str:
    if seconds >= 2 * 3600:
        return f"{seconds / 3600:,.0f} CPU-hours"
    return f"{seconds / 60:,.0f} CPU-minutes"


def check_size(design: SweepDesign, site: SiteConfig) -> int:
    """Refuse a design of more than ``design.max_runs`` runs, before any setting is built.

    Returns
    -------
    int
        The (settings x seeds) runs of the design (:func:`count_runs`).

    Raises
    ------
    ConfigError
        Too many runs: the message gives the count, the estimated CPU time and how to go on.
    """
    levels, _, n_settings = _sizing(design, site)
    n = n_settings * design.seeds
    if n <= design.max_runs:
        return n
    cpu = estimated_cpu_s(design, site)
    joiner = " + " if design.kind == "one_at_a_time" else " x "
    what = joiner.join(f"{len(v)} {k}" for k, v in levels.items())
    what = f"the baseline + {what} levels" if design.kind == "one_at_a_time" else f"{what} levels"
    raise ConfigError(
        f"sweep design '{design.name}' has {n_settings:,} settings ({what}) x {design.seeds:,} seeds = {n:,} runs, "
        f"above max_runs = {design.max_runs:,}: about {_cpu_text(cpu)} ({cpu / n:,.0f} CPU-s a run as on the "
        f"built-in bridge; bigger models take longer). Use fewer levels or seeds (--seeds), or set max_runs = {n} "
        f"in the sweep design file (format: examples/sweeps/ga_rates.toml) to run it anyway")


def _base_changes(design: SweepDesign) -> dict[str, Any]:
    base: dict[str, Any] = dict(design.baseline)
    if design.generations is not None:
        base["generations"] = design.generations
    return base


def resolve_settings(design: SweepDesign, site: SiteConfig) -> list[Setting]:
    """Every setting of ``design`` on ``site``, baseline first (one at a time) or in product order (grid).

    Parameters
    ----------
    design : SweepDesign
    site : SiteConfig
        The job whose resolved values are the baseline.

    Returns
    -------
    list of Setting
        Distinct settings (two levels resolving to the same configs appear once).

    Raises
    ------
    ConfigError
        More runs than ``design.max_runs`` (:func:`check_size`, before any setting is
        built), a level or baseline value the stage configs refuse (their message), or a
        camera change that would alter the visibility matrix (see module notes).
    """
    check_size(design, site)
    where = f"sweep design '{design.name}'"
    base_changes = _base_changes(design)
    b_ga, b_cov, b_cam = _build(site, base_changes, f"{where}, baseline")
    names = design.parameter_names
    base_values = {n: _value_of(PARAMETERS[n], b_ga, b_cov, b_cam) for n in names}
    site_range = _visibility_pitch_range(site.camera)

    def make(changes: Mapping[str, Any], label_of: Sequence[str] | None) -> Setting:
        desc = ", ".join(f"{k} = {v!r}" for k, v in changes.items())
        ga, cov, cam = _build(site, {**base_changes, **changes}, f"{where}, setting {desc}" if desc else where)
        for n in changes:
            if PARAMETERS[n].table == "camera" and PARAMETERS[n].field == "fov_deg" and cam.model != "cone":
                raise ConfigError(f"{where}: fov (camera.fov_deg) has no effect with camera.model = {cam.model!r}; "
                                  f"vary fov_h / fov_v instead")
        if _visibility_pitch_range(cam) != site_range:
            raise ConfigError(
                f"{where}, setting {desc}: with gimbal pitch limits [{cam.pitch_min_deg:g}, {cam.pitch_max_deg:g}] deg "
                f"the field of view changes which faces the visibility stage counts, so the coverage problem would "
                f"differ per FOV; set camera.pitch_min_deg = -90 and camera.pitch_max_deg = 90 (the paper's) or run "
                f"one sweep per FOV")
        values = {n: _value_of(PARAMETERS[n], ga, cov, cam) for n in names}
        varied = tuple(n for n in names if values[n] != base_values[n])
        shown = varied if label_of is None else tuple(label_of)
        label = "baseline" if not shown else " ".join(f"{n}={format_value(values[n])}" for n in shown)
        return Setting(label=label, values=values, varied=varied, ga=ga, coverage=cov, camera=cam)

    out: list[Setting] = []
    seen: set[str] = set()

    def add(s: Setting) -> None:
        ident = repr((s.ga, s.coverage, s.camera))
        if ident not in seen:
            seen.add(ident)
            out.append(s)

    if design.kind == "one_at_a_time":
        add(make({}, None))
        for name, levels in design.parameters:
            for v in levels:
                add(make({name: v}, None))
    else:
        for combo in itertools.product(*(levels for _, levels in design.parameters)):
            add(make(dict(zip(names, combo)), names))
    log.info("design %s: %d settings", design.name, len(out))
    return out
