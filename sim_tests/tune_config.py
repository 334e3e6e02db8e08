"""Sweep files for ``fishaware tune``: what to vary, over which scenarios and seeds, for how long.

A sweep is one YAML file loaded with ``fishaware.config`` (an unknown key, a wrong type or an
out-of-range value raises one ``ConfigError`` naming the file, the key path, what was expected and
what was found). ``grid`` maps planner settings (``planner.config.PlannerConfig`` field names,
e.g. ``standoff_body_lengths`` for k_BL) to lists of values; the sweep is their full Cartesian
product, times every scenario, times every seed. ``expand`` turns a sweep into ``RunSpec`` items,
each with a ``key`` that identifies the run's inputs exactly, so a resumed sweep can skip what is
already in the results file.

``config`` names a base config file: it goes through the loader every entry point uses
(``bridge.settings.load_settings``: ``default.yaml`` overlaid with the file), and its planner,
tracker, runtime and perception sections are what every closed-loop run starts from; the sweep's
``planner`` and ``grid`` values are laid over its planner section.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from control.config import RuntimeConfig
from estimation.config import TrackerConfig
from fishaware.config import ConfigError, UnknownKeyError, from_mapping, load_yaml, spec, to_mapping
from perception.routes import RoutesConfig
from perception.runner import PerceptionConfig
from planner.config import PlannerConfig
from sim_tests.scenario import load_scenario

LoopKind = Literal["closed_loop", "open_loop", "closed_loop_unaware"]
#: Loop kinds that fly the grid; the others are once-per-scenario-and-seed references.
GRID_LOOPS: tuple[str, ...] = ("closed_loop",)
KEY_VERSION = 1
_PLANNER_FIELDS = frozenset(f.name for f in dataclasses.fields(PlannerConfig))


@dataclass(frozen=True, slots=True)
class _SweepFile:
    """The keys of a sweep file (``grid`` and ``planner`` are checked field by field after)."""

    name: str = spec("sweep", doc="sweep name (default output folder runs/tune/<name>)")
    scenarios: tuple[str, ...] = spec(
        ("net_inspection",), doc="shipped scenario names or scenario YAML files"
    )
    seeds: tuple[int, ...] = spec((0,), 0, 2**31 - 1, "random seeds, one run per seed")
    loop: tuple[LoopKind, ...] = spec(
        ("closed_loop",),
        doc="closed_loop: the grid through the real runtime; open_loop: the fish-unaware path "
        "follower (one cheap reference row per scenario and seed); closed_loop_unaware: the "
        "real runtime with no fish given to the planner (reference)",
    )
    duration_s: float | None = spec(
        None, 0.1, 86400.0, "sim time budget per run, s (null: each scenario's own)"
    )
    quick_duration_s: float = spec(20.0, 0.1, 86400.0, "budget under --quick, s")
    rate: float = spec(
        0.0,
        0.0,
        1000.0,
        "closed loop: at most this many sim seconds per wall second (0: as fast as it goes; "
        "a seeded run is the same either way)",
    )
    perception: Literal["observation_model", "render"] = spec(
        "observation_model", doc="closed-loop perception route"
    )
    grid: Any = spec(None, doc="planner field -> list of values; the sweep is their product")
    planner: Any = spec(None, doc="planner fields held fixed for every closed-loop run")
    config: str | None = spec(
        None, doc="base config YAML laid over default.yaml (null: default.yaml alone)"
    )


@dataclass(frozen=True, slots=True)
class BaseConfig:
    """The sections of a sweep's base config that a closed-loop run uses (picklable).

    Attributes:
        source: the base config file, or ``"default config"``.
        planner: the planner section; the sweep's ``planner`` and ``grid`` values go over it.
        tracker: ``estimation.tracker``.
        runtime: ``runtime``.
        perception: ``perception`` (the ``render`` route only).
        routes: ``perception_routes`` (the ``render`` route only).
    """

    source: str
    planner: PlannerConfig
    tracker: TrackerConfig
    runtime: RuntimeConfig
    perception: PerceptionConfig
    routes: RoutesConfig


def load_base(path: str | None) -> BaseConfig:
    """The base of a sweep: ``default.yaml`` overlaid with ``path`` (``bridge.settings``).

    Raises:
        ConfigError: naming the base file (or default.yaml), the key path, expected and found.
    """
    from bridge.settings import load_settings  # the loader of run, sim and ros launch

    s = load_settings(path)
    return BaseConfig(
        source="default config" if path is None else path,
        planner=s.planner,
        tracker=s.estimation.tracker,
        runtime=s.runtime,
        perception=s.perception,
        routes=s.perception_routes,
    )


@dataclass(frozen=True, slots=True)
class SweepConfig:
    """A validated sweep.

    Attributes:
        name: sweep name.
        scenarios: scenario names or files, as given.
        seeds: random seeds.
        loops: loop kinds to fly.
        duration_s: sim budget override per run, s (None: the scenario's).
        quick_duration_s: budget under ``--quick``, s.
        rate: closed-loop clock rate, sim s per wall s.
        perception: closed-loop perception route.
        grid: ``((planner_field, (value, ...)), ...)`` in file order.
        planner: fixed planner overrides ``((field, value), ...)``.
        source: the file it came from.
        base: the base config's sections (``config``; default.yaml when not given).
    """

    name: str
    scenarios: tuple[str, ...]
    seeds: tuple[int, ...]
    loops: tuple[str, ...]
    duration_s: float | None
    quick_duration_s: float
    rate: float
    perception: str
    grid: tuple[tuple[str, tuple[Any, ...]], ...]
    planner: tuple[tuple[str, Any], ...]
    source: str
    base: BaseConfig

    @property
    def grid_names(self) -> tuple[str, ...]:
        """The swept planner fields, in file order."""
        return tuple(name for name, _ in self.grid)


@dataclass(frozen=True, slots=True)
class RunSpec:
    """One run of a sweep: everything a worker needs, picklable.

    Attributes:
        key: hex digest of the run's inputs (loop, scenario content, seed, budget, perception,
            effective planner settings); equal keys mean the same run.
        config_id: hex digest of the run's settings without scenario and seed (rows with the
            same ``config_id`` are the seeds and scenarios of one parameter set).
        loop: loop kind.
        scenario: scenario name or file, as given in the sweep.
        scenario_name: the scenario's ``name``.
        seed: random seed.
        duration_s: sim budget, s.
        rate: closed-loop clock rate.
        perception: closed-loop perception route.
        planner: planner overrides ``((field, value), ...)``, fixed then grid (open loop: empty).
        params: effective value of each swept field ``((field, value), ...)``; None for open loop.
        planner_cfg: the effective planner settings (base config with the overrides; None for
            open loop).
        base: the sweep's base config (tracker, runtime and perception of a closed-loop run).
    """

    key: str
    config_id: str
    loop: str
    scenario: str
    scenario_name: str
    seed: int
    duration_s: float
    rate: float
    perception: str
    planner: tuple[tuple[str, Any], ...]
    params: tuple[tuple[str, Any], ...] | None
    planner_cfg: PlannerConfig | None
    base: BaseConfig


def _digest(obj: Any) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def _planner_value(name: str, value: Any, source: str, path: str) -> Any:
    """``value`` converted and range-checked as ``PlannerConfig.<name>``; errors name ``path``."""
    try:
        cfg = from_mapping(PlannerConfig, {name: value}, source)
    except UnknownKeyError as exc:
        raise UnknownKeyError(source, path, name, exc.known) from None
    except ConfigError as exc:
        raise ConfigError(source, path, exc.expected, exc.found) from None
    return getattr(cfg, name)


def sweep_from_mapping(data: Any, source: str = "<sweep>") -> SweepConfig:
    """Validate a sweep mapping (as read from YAML) into a ``SweepConfig``.

    Raises:
        ConfigError: naming ``source``, the key path, what was expected and what was found.
    """
    if not isinstance(data, dict):
        raise ConfigError(source, "", "a mapping", data)
    raw = dict(data)
    if isinstance(raw.get("loop"), str):  # `loop: open_loop` is one kind
        raw["loop"] = [raw["loop"]]
    f = from_mapping(_SweepFile, raw, source)
    for key in ("scenarios", "seeds", "loop"):
        if not getattr(f, key):
            raise ConfigError(source, key, "a non-empty list", [])
    for key in ("scenarios", "seeds", "loop"):
        values = list(getattr(f, key))
        dup = next((v for i, v in enumerate(values) if v in values[:i]), None)
        if dup is not None:
            raise ConfigError(source, key, "distinct values", dup)
    grid: list[tuple[str, tuple[Any, ...]]] = []
    if f.grid is not None:
        if not isinstance(f.grid, dict):
            raise ConfigError(source, "grid", "a mapping of planner field to a list", f.grid)
        for name, values in f.grid.items():
            path = f"grid.{name}"
            if name not in _PLANNER_FIELDS:
                raise UnknownKeyError(source, path, name, _PLANNER_FIELDS)
            if not isinstance(values, list) or not values:
                raise ConfigError(source, path, "a non-empty list of values", values)
            conv = tuple(
                _planner_value(str(name), v, source, f"{path}[{i}]") for i, v in enumerate(values)
            )
            dup = next((v for i, v in enumerate(conv) if v in conv[:i]), None)
            if dup is not None:
                raise ConfigError(source, path, "distinct values", dup)
            grid.append((str(name), conv))
    fixed: list[tuple[str, Any]] = []
    if f.planner is not None:
        if not isinstance(f.planner, dict):
            raise ConfigError(source, "planner", "a mapping of planner fields", f.planner)
        swept = {n for n, _ in grid}
        for name, value in f.planner.items():
            if name in swept:
                raise ConfigError(source, f"planner.{name}", "a field not also swept in grid", name)
            fixed.append((str(name), _planner_value(str(name), value, source, f"planner.{name}")))
    for i, sc in enumerate(f.scenarios):
        try:
            load_scenario(sc)
        except ConfigError as exc:
            raise ConfigError(
                source, f"scenarios[{i}]", f"a loadable scenario ({exc})", sc
            ) from None
    try:
        base = load_base(f.config)
    except ConfigError as exc:
        if exc.source == f.config and exc.expected == "a readable YAML file":
            found = f"{f.config} ({exc.found})"  # a missing file: name where it was given
            raise ConfigError(source, "config", "a readable config YAML file", found) from None
        raise
    return SweepConfig(
        name=f.name,
        scenarios=f.scenarios,
        seeds=f.seeds,
        loops=tuple(f.loop),
        duration_s=f.duration_s,
        quick_duration_s=f.quick_duration_s,
        rate=f.rate,
        perception=f.perception,
        grid=tuple(grid),
        planner=tuple(fixed),
        source=source,
        base=base,
    )


def load_sweep(path: str | Path) -> SweepConfig:
    """Load and validate a sweep YAML file (see the module docstring)."""
    return sweep_from_mapping(load_yaml(path), str(path))


def planner_config(
    overrides: Sequence[tuple[str, Any]], base: PlannerConfig | None = None
) -> PlannerConfig:
    """``base`` (default: ``PlannerConfig()``) with ``overrides`` applied.

    Raises:
        ValueError: the combination breaks a cross-field rule (hard minimum above k_BL).
    """
    return dataclasses.replace(base or PlannerConfig(), **dict(overrides))


def _base_ident(sweep: SweepConfig, loop: str) -> dict[str, Any]:
    """The base config's sections that decide a run's result, for its key (none: open loop)."""
    if loop == "open_loop":
        return {}
    out = {"tracker": to_mapping(sweep.base.tracker), "runtime": to_mapping(sweep.base.runtime)}
    if sweep.perception == "render":
        out["perception_section"] = to_mapping(sweep.base.perception)
        out["routes"] = to_mapping(sweep.base.routes)
    return out


@dataclass(frozen=True, slots=True)
class Expansion:
    """The runs of a sweep and the grid points that were left out.

    Attributes:
        runs: every run, grid order (scenario, seed innermost).
        skipped: ``(grid point, reason)`` for combinations ``PlannerConfig`` rejects.
    """

    runs: tuple[RunSpec, ...]
    skipped: tuple[tuple[tuple[tuple[str, Any], ...], str], ...]


def expand(sweep: SweepConfig, quick: bool = False) -> Expansion:
    """All runs of ``sweep``: grid points x scenarios x seeds per grid loop, plus references.

    A grid point whose combination ``PlannerConfig`` rejects (e.g. a hard minimum above k_BL) is
    skipped and reported, not run.

    Args:
        sweep: the validated sweep.
        quick: cap every run's budget at ``sweep.quick_duration_s``.
    """
    scenarios = [(s, load_scenario(s)) for s in sweep.scenarios]
    names = [n for n, _ in sweep.grid]
    points = [tuple(zip(names, combo, strict=True)) for combo in
              itertools.product(*(v for _, v in sweep.grid))]  # fmt: skip
    runs: list[RunSpec] = []
    skipped: list[tuple[tuple[tuple[str, Any], ...], str]] = []
    valid: list[tuple[tuple[tuple[str, Any], ...], PlannerConfig]] = []
    for point in points:
        try:
            valid.append((point, planner_config(sweep.planner + point, sweep.base.planner)))
        except ValueError as exc:
            skipped.append((point, str(exc)))
    fixed_cfg = planner_config(sweep.planner, sweep.base.planner)

    def budget(scn_duration_s: float) -> float:
        d = scn_duration_s if sweep.duration_s is None else sweep.duration_s
        return min(d, sweep.quick_duration_s) if quick else d

    for loop in sweep.loops:
        combos: list[tuple[Any, tuple[tuple[str, Any], ...], PlannerConfig | None]]
        if loop in GRID_LOOPS:
            combos = [(point, sweep.planner + point, cfg) for point, cfg in valid]
        elif loop == "closed_loop_unaware":
            combos = [((), sweep.planner, fixed_cfg)]
        else:
            combos = [((), (), None)]
        for _, overrides, pcfg in combos:
            settings = {
                "loop": loop,
                "perception": sweep.perception if loop != "open_loop" else None,
                "planner": None if pcfg is None else to_mapping(pcfg),
                "duration": sweep.duration_s,
                "quick": sweep.quick_duration_s if quick else None,
                **_base_ident(sweep, loop),
            }
            config_id = _digest(settings)
            params = None
            if pcfg is not None:
                params = tuple((n, getattr(pcfg, n)) for n in names)
            for given, scn in scenarios:
                for seed in sweep.seeds:
                    d = budget(scn.duration_s)
                    ident = {
                        "v": KEY_VERSION,
                        "loop": loop,
                        "scenario": to_mapping(scn),
                        "seed": seed,
                        "duration_s": d,
                        "perception": settings["perception"],
                        "planner": settings["planner"],
                        **_base_ident(sweep, loop),
                    }
                    runs.append(
                        RunSpec(
                            key=_digest(ident),
                            config_id=config_id,
                            loop=loop,
                            scenario=given,
                            scenario_name=scn.name,
                            seed=seed,
                            duration_s=d,
                            rate=sweep.rate,
                            perception=sweep.perception,
                            planner=tuple(overrides),
                            params=params,
                            planner_cfg=pcfg,
                            base=sweep.base,
                        )
                    )
    if not runs:
        reasons = "; ".join(r for _, r in skipped[:3])
        raise ConfigError(sweep.source, "grid", "at least one valid combination", reasons)
    return Expansion(tuple(runs), tuple(skipped))
