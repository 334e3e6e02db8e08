"""The paper's evaluation as arithmetic: Table 2 (with MAE and its CI), Table 1, Figures 6 and 9.

Føre et al. (2025, section 2.5) compared their pipelines by hand; these functions compute the
same quantities from per-frame observations, so ``fishaware evaluate`` can produce them for any
set of pipelines on any recordings:

- **Table 2**: per case and pipeline, mean +- sd of the per-frame closest-fish distance; with a
  reference per case, the mean absolute error over the cases and its 95 % confidence interval
  ``MAE +- t_{0.975, n-1} s / sqrt(n)`` (s the sample sd of the absolute errors). That formula
  reproduces the paper's numbers from its own table (SegmentDepth 0.205 m, 0.050-0.360;
  DepthAnything 0.412, 0.148-0.676; SuperGlue 0.187, 0.073-0.300).
- **Figure 9**: fins tracked by each pipeline, as a percentage of the monocular pipeline's count.
- **Table 1**: per-fish distance rankings in one frame, and how far the pipelines agree
  (Kendall's tau, identical ranks, and the paper's "consensus": a pipeline's slot agrees with at
  least one other pipeline).
- **Figure 6**: a fish's 3D trajectory, raw and Savitzky-Golay smoothed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal, stats

from fishaware.frames import FloatArray


@dataclass(frozen=True, slots=True)
class MeanSd:
    """Mean and sample standard deviation (ddof 1) of some values, with their count."""

    mean: float
    sd: float
    n: int


def mean_sd(values: FloatArray) -> MeanSd:
    """Mean +- sample sd (NaN sd for one value, NaN both for none)."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return MeanSd(float("nan"), float("nan"), 0)
    sd = float(np.std(v, ddof=1)) if len(v) > 1 else float("nan")
    return MeanSd(float(v.mean()), sd, len(v))


def closest_distance_m(position_m: FloatArray) -> float:
    """Distance from the camera to the nearest fish of one frame, m (NaN with no fish)."""
    p = np.asarray(position_m, dtype=np.float64).reshape(-1, 3)
    r = np.linalg.norm(p, axis=1)
    r = r[np.isfinite(r)]
    return float(r.min()) if len(r) else float("nan")


@dataclass(frozen=True, slots=True)
class MaeCi:
    """Mean absolute error over cases and its confidence interval (t distribution).

    Attributes:
        mae: mean of ``|estimate - reference|`` over the cases, m.
        ci_lo, ci_hi: ``mae -+ t_{(1+c)/2, n-1} s / sqrt(n)``, m.
        sd: sample sd of the absolute errors, m.
        n: number of cases.
        confidence: the interval's confidence level.
    """

    mae: float
    ci_lo: float
    ci_hi: float
    sd: float
    n: int
    confidence: float


def mae_ci(estimate: FloatArray, reference: FloatArray, confidence: float = 0.95) -> MaeCi:
    """MAE of per-case estimates against references with a t-distribution confidence interval.

    Cases where either value is missing (NaN) are left out. With fewer than two cases the
    interval is NaN.
    """
    e = np.asarray(estimate, dtype=np.float64).reshape(-1)
    r = np.asarray(reference, dtype=np.float64).reshape(-1)
    if e.shape != r.shape:
        raise ValueError(f"mae_ci: expected equal lengths, found {len(e)} and {len(r)}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence: expected a value in (0, 1), found {confidence}")
    ok = np.isfinite(e) & np.isfinite(r)
    a = np.abs(e[ok] - r[ok])
    n = len(a)
    if n == 0:
        nan = float("nan")
        return MaeCi(nan, nan, nan, nan, 0, confidence)
    mae = float(a.mean())
    if n < 2:
        return MaeCi(mae, float("nan"), float("nan"), float("nan"), 1, confidence)
    sd = float(np.std(a, ddof=1))
    half = float(stats.t.ppf(0.5 + confidence / 2.0, n - 1)) * sd / np.sqrt(n)
    return MaeCi(mae, mae - half, mae + half, sd, n, confidence)


def percent_of(counts: dict[str, int], base: int) -> dict[str, float]:
    """Each count as a percentage of ``base`` (NaN when the base is zero)."""
    return {k: (100.0 * v / base if base > 0 else float("nan")) for k, v in counts.items()}


def ranks(distance_by_id: dict[int, float]) -> dict[int, int]:
    """Rank 1 (closest) .. n of each id by distance (ties broken by id)."""
    order = sorted(distance_by_id, key=lambda i: (distance_by_id[i], i))
    return {fid: k + 1 for k, fid in enumerate(order)}


@dataclass(frozen=True, slots=True)
class RankAgreement:
    """How two pipelines' rankings of the same fish agree.

    Attributes:
        a, b: pipeline names.
        n: fish ranked by both.
        kendall_tau: Kendall's tau-b of their distances (NaN below 2 fish).
        same_rank_fraction: fish given the same rank (ranks recomputed over the common fish).
    """

    a: str
    b: str
    n: int
    kendall_tau: float
    same_rank_fraction: float


def rank_agreement(
    distances: dict[str, dict[int, float]],
) -> tuple[list[RankAgreement], dict[str, float]]:
    """Pairwise agreement of pipelines' rankings, and each pipeline's consensus fraction.

    The consensus of a pipeline (the paper's check of SegmentDepth, section 3.1.1) is the
    fraction of its rank slots whose fish is in the same slot for at least one other pipeline,
    counted over the fish every pipeline ranked.
    """
    names = list(distances)
    pairs: list[RankAgreement] = []
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            common = sorted(set(distances[a]) & set(distances[b]))
            if not common:
                pairs.append(RankAgreement(a, b, 0, float("nan"), float("nan")))
                continue
            da = np.array([distances[a][k] for k in common])
            db = np.array([distances[b][k] for k in common])
            tau = float(stats.kendalltau(da, db).statistic) if len(common) > 1 else float("nan")
            ra = ranks(dict(zip(common, da, strict=True)))
            rb = ranks(dict(zip(common, db, strict=True)))
            same = float(np.mean([ra[k] == rb[k] for k in common]))
            pairs.append(RankAgreement(a, b, len(common), tau, same))
    shared = set.intersection(*(set(d) for d in distances.values())) if distances else set()
    consensus: dict[str, float] = {}
    if len(names) > 1 and shared:
        rk = {p: ranks({k: distances[p][k] for k in shared}) for p in names}
        for p in names:
            agree = [any(rk[p][k] == rk[q][k] for q in names if q != p) for k in shared]
            consensus[p] = float(np.mean(agree))
    return pairs, consensus


def savgol_smooth(values: FloatArray, window: int, order: int) -> FloatArray:
    """Savitzky-Golay smoothing along axis 0 (the paper's Figure 6 curves).

    The window is shrunk to the largest odd length the data allow (and returned unchanged when
    fewer than ``order + 2`` samples exist).
    """
    v = np.asarray(values, dtype=np.float64)
    n = len(v)
    w = min(window, n if n % 2 else n - 1)
    if w <= order:
        return v.copy()
    out: FloatArray = signal.savgol_filter(v, w, order, axis=0)
    return out
