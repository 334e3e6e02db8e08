"""Observation-to-track association: chi-square gate, 2D-id hint, Hungarian assignment.

Global nearest neighbour (Blackman & Popoli 1999, sec. 6.2) with a likelihood-ratio test: each
pair of a predicted track and an observation inside the Mahalanobis gate costs
``d^2 + ln det S + 3 ln 2 pi`` (twice the negative log-likelihood of the fix under the track), and
an observation left to start a new track costs ``-2 ln(density)`` with ``density`` the expected
number of new fish and clutter fixes per m^3. A coasting track whose covariance has grown large
therefore only takes a fix that it explains better than a newcomer would, instead of swallowing
clutter and its neighbours' fixes. An observation carrying the 2D id last seen on the track
costs ``id_hint_bonus`` less, one carrying a different id ``id_hint_bonus`` more. The hint only
reorders pairs already inside the gate, so an id that switched when two fish crossed cannot
pull a track onto the wrong fish once the fish have separated. The assignment minimises the
summed cost (scipy's ``linear_sum_assignment``, the Hungarian / Jonker-Volgenant method).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import min_weight_full_bipartite_matching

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
    new_track_cost: float = np.inf,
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
        id_hint_bonus: cost reduction for a matching 2D id, increase for a different one.
        new_track_cost: cost of explaining an observation as a new fish or clutter,
            ``-2 ln(density per m^3)``; inf assigns every gated pair it can.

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
    both = (obs_hint_id[oi] >= 0) & (track_hint_id[ti] >= 0)
    agree = np.where(both, np.where(track_hint_id[ti] == obs_hint_id[oi], -1.0, 1.0), 0.0)
    cost_pairs = d2 + logdet + 3.0 * np.log(2.0 * np.pi) + id_hint_bonus * agree
    # Only rows and columns with at least one gated pair enter the assignment. One extra row per
    # observation stands for "a new fish or clutter" at cost new_track_cost, so a pair is made
    # only when the track explains the fix better than a newcomer would.
    rows, ti_local = np.unique(ti, return_inverse=True)
    cols, oi_local = np.unique(oi, return_inverse=True)
    nr, nc = len(rows), len(cols)
    # Sparse assignment (LAPJVsp): only gated pairs and the newcomer options are edges. Every
    # column is matched exactly once, so shifting all weights by one constant (to make them
    # positive, as the solver needs) does not change the optimum.
    weights = np.concatenate([cost_pairs, np.full(nc, new_track_cost)])
    finite = np.isfinite(weights)
    shift = 1.0 - float(weights[finite].min())
    r_idx = np.concatenate([ti_local, nr + np.arange(nc)])[finite]
    c_idx = np.concatenate([oi_local, np.arange(nc)])[finite]
    graph = csr_matrix((weights[finite] + shift, (r_idx, c_idx)), shape=(nr + nc, nc))
    try:
        r, c = min_weight_full_bipartite_matching(graph)
    except ValueError:  # no full matching: an infinite newcomer cost left a column unmatched
        dense = np.full((nr + nc, nc), _FORBIDDEN)
        dense[r_idx, c_idx] = weights[finite] + shift
        r, c = linear_sum_assignment(dense)
        keep = dense[r, c] < _FORBIDDEN
        r, c = r[keep], c[keep]
    ok = r < nr
    r, c = r[ok], c[ok]
    d2_full = np.full((len(rows), len(cols)), np.nan)
    d2_full[ti_local, oi_local] = d2
    return rows[r].astype(np.int64), cols[c].astype(np.int64), d2_full[r, c]
