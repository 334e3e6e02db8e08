"""The control core: one object that owns the whole tick, with no I/O (``Controller.step``)."""

from control.config import RuntimeConfig
from control.core import ControlCounters, ControlInputs, Controller, Decision
from control.supervisor import RuntimeMode, WatchdogConfig
from control.velocity_loop import VelocityLoopConfig
from fishaware.types import CommandKind

__all__ = [
    "CommandKind",
    "ControlCounters",
    "ControlInputs",
    "Controller",
    "Decision",
    "RuntimeConfig",
    "RuntimeMode",
    "VelocityLoopConfig",
    "WatchdogConfig",
]
