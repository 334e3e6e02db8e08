"""How far the controller lets the vehicle go from its mission reference, whatever the camera shows.

Yielding to a school and backing away from a fish move the vehicle where the fish push it, and
so may a plan that keeps its standoff from fish that stay in front of it. Fish in a recording
(or a camera fault) can push forever: a recording's fish keep their image positions whatever the
vehicle does, so to the tracker they follow it. The bound: the vehicle may be at most
``max_excursion_m`` from where the mission has it now (world NED, 3D: the path point at the
vehicle's progress, or the station; not the reference, which may lead by ``max_lead_m``), and
inside the net
keep-out of the planner's pen (``pen_radius_m - net_margin_m - r_vehicle`` from ``pen_centre_m``,
horizontally). Past either, a command that would take it farther out is replaced by a hold over
ground (the controller cancels the estimated drift); a command back in passes, so a vehicle that
was pushed out returns when the planner finds a way.
"""

from __future__ import annotations

import numpy as np

from fishaware.frames import FloatArray
from planner.config import PlannerConfig


def excursion_m(position_m: FloatArray, reference_m: FloatArray) -> float:
    """Distance from the vehicle to the reference point, m (world NED, 3D)."""
    return float(np.linalg.norm(np.asarray(position_m, float) - np.asarray(reference_m, float)))


def outward_reason(
    position_m: FloatArray,
    velocity_m_s: FloatArray,
    reference_m: FloatArray,
    max_excursion_m: float,
    planner: PlannerConfig,
    r_vehicle_m: float,
) -> str | None:
    """Why ``velocity_m_s`` may not be flown from ``position_m`` (None: it may).

    Args:
        position_m: (3,) vehicle position, world NED, m.
        velocity_m_s: (3,) the command's velocity over ground, world NED, m/s.
        reference_m: (3,) where the mission has the vehicle now, world NED, m.
        max_excursion_m: the bound, m (0: no bound from the reference).
        planner: the pen (``pen_centre_m``, ``pen_radius_m``, ``net_margin_m``).
        r_vehicle_m: hull radius, m.
    """
    p = np.asarray(position_m, dtype=float)
    v = np.asarray(velocity_m_s, dtype=float)
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v))):
        return None
    out = p - np.asarray(reference_m, dtype=float)
    dist = float(np.linalg.norm(out))
    if max_excursion_m > 0 and dist >= max_excursion_m and float(v @ out) > 0:
        return f"{dist:.1f} m from its mission, at the {max_excursion_m:g} m max_excursion_m bound"
    radial = p[:2] - np.asarray(planner.pen_centre_m, dtype=float)
    r = float(np.linalg.norm(radial))
    r_eff = planner.pen_radius_m - planner.net_margin_m - r_vehicle_m
    if r >= r_eff and float(v[:2] @ radial) > 0:
        return f"{r:.1f} m from the pen centre, at the net keep-out ({r_eff:.1f} m)"
    return None
