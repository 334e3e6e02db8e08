"""The whole configuration file: one section per component, each its component's dataclass.

``load_settings(None)`` reads the shipped ``fishaware/config/default.yaml``; ``load_settings(path)``
reads a user's file, where every section and key is optional (omitted ones take the defaults)
and an unknown section or key, a wrong type or an out-of-range value is one ``ConfigError``
naming the file, the key path, what was expected and what was found.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from bridge.mavlink.config import MavlinkConfig
from bridge.run_cli import RunConfig
from control import RuntimeConfig
from estimation.config import EstimationConfig
from fishaware.config import from_mapping, load_yaml
from fishaware.mission import MissionConfig
from fishaware.rig import StereoRigConfig, VehicleBodyConfig
from perception.routes import RoutesConfig
from perception.runner import PerceptionConfig
from planner.config import PlannerConfig

DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "fishaware" / "config" / "default.yaml"


@dataclass(frozen=True, slots=True)
class Settings:
    """Every component's settings, as the config file's top-level sections."""

    rig: StereoRigConfig = field(default_factory=StereoRigConfig)
    vehicle_body: VehicleBodyConfig = field(default_factory=VehicleBodyConfig)
    mission: MissionConfig = field(default_factory=MissionConfig)
    estimation: EstimationConfig = field(default_factory=EstimationConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    perception_routes: RoutesConfig = field(default_factory=RoutesConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    runtime: RuntimeConfig = field(default_factory=RuntimeConfig)
    mavlink: MavlinkConfig = field(default_factory=MavlinkConfig)
    run: RunConfig = field(default_factory=RunConfig)


def load_settings(path: str | Path | None = None) -> Settings:
    """Settings from ``path`` (None: the shipped default config)."""
    p = DEFAULT_CONFIG if path is None else Path(path)
    return from_mapping(Settings, load_yaml(p), str(p))
