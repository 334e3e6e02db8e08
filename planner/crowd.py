"""Yielding to a school at the vehicle: creep toward the reference, never toward a close fish.

When ``PlannerConfig.crowd_fish`` tracked fish are inside their soft standoff at once, the MPC's
standoff cannot be met in any direction: every escape closes on another fish that is already too
close, and OSQP spends its budget trading dozens of violated rows against each other. A still
vehicle is what salmon part around, so the planner yields instead. The command is closed form
(no QP): the velocity that closes the gap to the reference's first point over
``crowd_time_constant_s``, capped at ``crowd_speed_m_s``; from inside some fish's hard minimum,
straight away from the nearest such fish at that speed instead. Then every component toward a
fish inside its soft standoff is removed (projected out, a few passes; what still closes on one
after them is dropped to a stop), as are components past the depth limits or the net keep-out.
"""

from __future__ import annotations

import numpy as np

from fishaware.frames import FloatArray
from planner.config import PlannerConfig
from planner.fallback import keep_inside

#: Projection passes before a velocity that still closes on a close fish is dropped to zero.
_PASSES = 4


def yield_velocity(
    position_m: FloatArray,
    target_m: FloatArray,
    fish_m: FloatArray,
    d_soft_m: FloatArray,
    d_hard_m: FloatArray,
    cfg: PlannerConfig,
    r_vehicle_m: float,
) -> FloatArray:
    """(3,) world NED velocity while yielding, m/s, at most ``crowd_speed_m_s`` in norm.

    Args:
        position_m: (3,) vehicle position now, world NED, m.
        target_m: (3,) where the mission wants the vehicle (the reference's first point), m.
        fish_m: (n, 3) fish (tracked fin) positions now, m.
        d_soft_m: (n,) soft standoff of each fish, vehicle centre to fin, m.
        d_hard_m: (n,) hard minimum of each fish, m.
        cfg: planner settings (``crowd_speed_m_s``, ``crowd_time_constant_s``).
        r_vehicle_m: hull radius, m.
    """
    p = np.asarray(position_m, dtype=np.float64)
    speed = cfg.crowd_speed_m_s
    rel = p[None] - np.asarray(fish_m, dtype=np.float64).reshape(-1, 3)  # fish -> vehicle
    dist = np.linalg.norm(rel, axis=1)
    n = rel / np.maximum(dist, 1e-9)[:, None]
    inside_hard = dist < np.asarray(d_hard_m)
    if np.any(inside_hard & (dist > 1e-6)):
        ratio = np.where(inside_hard & (dist > 1e-6), dist / d_hard_m, np.inf)
        v = speed * n[int(np.argmin(ratio))]
    else:
        gap = np.asarray(target_m, dtype=np.float64) - p
        v = gap / cfg.crowd_time_constant_s
        norm = float(np.linalg.norm(v))
        if norm > speed:
            v *= speed / norm
    close = (dist < np.asarray(d_soft_m)) & (dist > 1e-6)
    N = n[close]
    for _ in range(_PASSES):
        closing = -(N @ v)
        worst = int(np.argmax(closing)) if len(N) else -1
        if worst < 0 or closing[worst] <= 1e-9:
            break
        v = v + closing[worst] * N[worst]
    if len(N) and float(np.max(-(N @ v))) > 1e-9:
        v = np.zeros(3)
    return keep_inside(p, v, cfg, r_vehicle_m)
