"""Observation-to-track association: chi-square gate, 2D-id hint, Hungarian assignment.

Global nearest neighbour (Blackman & Popoli 1999, sec. 6.2): each pair of a predicted track and
an observation inside the Mahalanobis gate costs ``d^2 + ln det S`` (the negative log-likelihood
up to a constant, so a coasting track with a large covariance does not swallow its neighbours'
fixes); an observation carrying the 2D id last seen on the track costs ``id_hint_bonus`` less. The
hint only reorders pairs already inside the gate, so an id that switched when two fish crossed
cannot pull a track onto the wrong fish once the fish have separated. The assignment maximises
the number of gated pairs first, then minimises the summed cost (scipy's
``linear_sum_assignment``, the Hungarian / Jonker-Volgenant method).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from fishaware.frames import FloatArray
from fishaware.types import IntArray

_FORBIDDEN = 1e9


def associate(
    track_position_m: FloatArray,
    track_cov_m2: FloatArray,
    track_hint_id: IntArray,
    obs_position_m: FloatArray,
    obs_cov_m2: FloatArray,
    obs_hint_id: IntArray,
    gate_chi2: float,
    id_hint_bonus: float,
) -> tuple[IntArray, IntArray, FloatArray]:
    """Assign observations to tracks.

    Args:
        track_position_m: (n, 3) predicted track positions, world NED, m.
        track_cov_m2: (n, 3, 3) their position covariances, m^2.
        track_hint_id: (n,) 2D id last associated with each track (-1 none).
        obs_position_m: (m, 3) observed positions, world NED, m.
        obs_cov_m2: (m, 3, 3) their covariances, m^2.
        obs_hint_id: (m,) 2D tracker id of each observation (-1 none).
        gate_chi2: squared Mahalanobis gate (chi-square, 3 dof).
        id_hint_bonus: cost reduction for a matching 2D id.

    Returns:
        ``(track_idx, obs_idx, d2)``: the assigned pairs and their squared Mahalanobis
        distances, each (k,).
    """
    n, m = len(track_position_m), len(obs_position_m)
    empty = np.zeros(0, np.int64)
    if n == 0 or m == 0:
        return empty, empty.copy(), np.zeros(0)
    diff = obs_position_m[None, :, :] - track_position_m[:, None, :]  # (n, m, 3)
    dist2 = np.einsum("nmk,nmk->nm", diff, diff)
    # d^2 >= |y|^2 / lambda_max(S) >= |y|^2 / tr(S): pairs beyond this bound cannot pass the
    # gate, so only the rest need a 3x3 solve.
    trace = (
        np.trace(track_cov_m2, axis1=1, axis2=2)[:, None]
        + np.trace(obs_cov_m2, axis1=1, axis2=2)[None, :]
    )
    ti, oi = np.nonzero(dist2 <= gate_chi2 * trace)
    if len(ti) == 0:
        return empty, empty.copy(), np.zeros(0)
    S = track_cov_m2[ti] + obs_cov_m2[oi]
    y = diff[ti, oi]
    d2 = np.einsum("ki,ki->k", y, np.linalg.solve(S, y[..., None])[..., 0])
    inside = d2 <= gate_chi2
    ti, oi, d2, S = ti[inside], oi[inside], d2[inside], S[inside]
    if len(ti) == 0:
        return empty, empty.copy(), np.zeros(0)
    _, logdet = np.linalg.slogdet(S)
    hint = (obs_hint_id[oi] >= 0) & (track_hint_id[ti] == obs_hint_id[oi])
    cost_pairs = d2 + logdet - id_hint_bonus * hint
    # Only rows and columns with at least one gated pair enter the assignment.
    rows, ti_local = np.unique(ti, return_inverse=True)
    cols, oi_local = np.unique(oi, return_inverse=True)
    # Shift costs to be positive so that "more gated pairs" always beats "cheaper pairs".
    shift = cost_pairs.min()
    cost = np.full((len(rows), len(cols)), _FORBIDDEN)
    cost[ti_local, oi_local] = cost_pairs - shift
    r, c = linear_sum_assignment(cost)
    ok = cost[r, c] < _FORBIDDEN
    r, c = r[ok], c[ok]
    d2_full = np.full((len(rows), len(cols)), np.nan)
    d2_full[ti_local, oi_local] = d2
    return rows[r].astype(np.int64), cols[c].astype(np.int64), d2_full[r, c]
