"""Planner: the fish-aware MPC, its vehicle model, standoff constraints, missions and fallbacks.

API: ``Planner(cfg, body).horizon_times(now_s)``, ``.speed_scale(state, fish, now_s)`` and
``.solve(state, fish, reference, now_s) -> PlanResult``; see docs/planner.md.
"""

from planner.config import PlannerConfig
from planner.mpc import Planner, PlanResult, PlanStatus

__all__ = ["PlanResult", "PlanStatus", "Planner", "PlannerConfig"]
