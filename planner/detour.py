"""Reference shaping: reference points inside a fish's standoff are moved to its edge.

A tracking MPC whose reference runs straight through an obstacle, with a horizon shorter than
the obstacle is wide, parks in front of it: the projections of the reference onto the standoff
ball all lie on its near side (a local minimum of the true problem, not a solver fault). So
before the QP is built, each reference point that lies inside the horizontal disc of a fish's
soft standoff (at the point's depth) is moved sideways, perpendicular to the travel direction,
to the disc's edge, on the side the vehicle already passes (starboard when exactly on the line).
Where the reference does not move (station keeping, hold) the point is pushed radially out.
The shaped reference is part of the problem statement (``theta``) that both the QP and the
reference NLP solve, so it changes what is optimal, never how well it is solved.
"""

from __future__ import annotations

import numpy as np

from fishaware.frames import FloatArray


def shape_reference(
    ref_m: FloatArray,
    travel: FloatArray,
    position_m: FloatArray,
    fish_m: FloatArray,
    d_soft_m: FloatArray,
) -> FloatArray:
    """The reference positions (H, 3) with points inside fish standoffs moved to their edge.

    Args:
        ref_m: (H, 3) reference positions, world NED, m.
        travel: (H, 2) unit horizontal travel directions (zeros where standing still).
        position_m: (3,) vehicle position now, m (picks the side to pass on).
        fish_m: (k, H, 3) predicted fish positions, nearest-to-violation first, m.
        d_soft_m: (k, H) soft standoffs, m.
    """
    out = np.array(ref_m, dtype=float, copy=True)
    p0 = np.asarray(position_m, dtype=float)
    for i in range(len(fish_m)):
        f = fish_m[i]
        dz = out[:, 2] - f[:, 2]
        r_h2 = d_soft_m[i] ** 2 - dz**2
        rel = out[:, :2] - f[:, :2]
        inside = (r_h2 > 0) & (np.einsum("kj,kj->k", rel, rel) < r_h2)
        if not np.any(inside):
            continue
        r_h = np.sqrt(np.maximum(r_h2, 0.0))
        for k in np.flatnonzero(inside):
            t = travel[k]
            if t @ t > 0.25:
                perp = np.array([-t[1], t[0]])
                side_ref = (p0[:2] - f[k, :2]) @ perp
                sign = -1.0 if side_ref < -1e-9 else 1.0
                along = rel[k] @ t
                lateral = np.sqrt(max(r_h[k] ** 2 - along**2, 0.0))
                out[k, :2] = f[k, :2] + along * t + sign * lateral * perp
            else:
                direction = rel[k] if rel[k] @ rel[k] > 1e-12 else p0[:2] - f[k, :2]
                norm = float(np.linalg.norm(direction))
                unit = direction / norm if norm > 1e-9 else np.array([1.0, 0.0])
                out[k, :2] = f[k, :2] + r_h[k] * unit
    return out
