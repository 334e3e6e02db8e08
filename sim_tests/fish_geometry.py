"""Where a simulated salmon's caudal fin is, shared by the observation model and the renderer.

A fish is described by its body centre, unit swimming direction and body length BL (fork length).
The caudal fin is the tracked keypoint (Føre et al. 2025 track fins, not bodies): its centre sits
``FIN_OFFSET_BL`` behind the body centre; the fin is a thin, roughly vertical plate
``FIN_HEIGHT_BL`` tall and ``FIN_LENGTH_BL`` long (salmon: fin span ~ 0.2 BL).
"""

from __future__ import annotations

import numpy as np

from fishaware.frames import FloatArray

FIN_OFFSET_BL = 0.45
FIN_HEIGHT_BL = 0.20
FIN_LENGTH_BL = 0.10
BODY_HEIGHT_BL = 0.22
BODY_WIDTH_BL = 0.12


def swim_direction(velocity_m_s: FloatArray, fallback: FloatArray | None = None) -> FloatArray:
    """Unit swimming directions (n, 3) from velocities; ``fallback`` (n, 3) where speed ~ 0."""
    v = np.asarray(velocity_m_s, dtype=float)
    speed = np.linalg.norm(v, axis=1, keepdims=True)
    if fallback is None:
        fallback = np.tile([1.0, 0.0, 0.0], (len(v), 1))
    return np.where(speed > 1e-6, v / np.maximum(speed, 1e-12), fallback)


def caudal_fin_centre(
    centre_m: FloatArray, direction: FloatArray, body_length_m: FloatArray
) -> FloatArray:
    """Caudal-fin centres (n, 3), world NED, from body centres, unit directions and lengths."""
    return np.asarray(centre_m) - FIN_OFFSET_BL * np.asarray(body_length_m)[:, None] * direction


def caudal_fin_corners(
    centre_m: FloatArray, direction: FloatArray, body_length_m: FloatArray
) -> FloatArray:
    """The fin plate's four corners (n, 4, 3), world NED: a vertical rectangle along the body."""
    fin = caudal_fin_centre(centre_m, direction, body_length_m)
    bl = np.asarray(body_length_m)[:, None]
    up = np.array([0.0, 0.0, -1.0])
    half_len = 0.5 * FIN_LENGTH_BL * bl * direction
    half_h = 0.5 * FIN_HEIGHT_BL * bl * up
    return np.stack(
        [
            fin - half_len - half_h,
            fin + half_len - half_h,
            fin + half_len + half_h,
            fin - half_len + half_h,
        ],
        axis=1,
    )
