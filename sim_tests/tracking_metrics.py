"""Tracker figures against the simulator's ground truth, for ``metrics.json``.

At each evaluated time the confirmed and coasting tracks are matched one-to-one to the fish that
are present (Hungarian assignment on Euclidean distance, pairs farther than
``match_distance_m`` left unmatched), as in the CLEAR-MOT metrics (Bernardin & Stiefelhagen
2008). From the matches:

- ``tracking.position_rmse_m``: RMS position error of matched pairs, m;
- ``tracking.id_switches``: times a fish's matched track differs from the one it last had;
- ``tracking.false_tracks``: tracks matched to no fish for more than half of the times they
  were reported;
- ``tracking.nees_mean``: mean position NEES (3 dof, expected 3 for a consistent tracker) of
  matched pairs;
- ``tracking.id_persistence``: fraction of fish seen that were matched to one track only;
- ``tracking.matched_fraction``: fraction of fish-times with a matched track.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from fishaware.frames import FloatArray
from fishaware.types import FishTracks, IntArray, TrackStatus


@dataclass(frozen=True, slots=True)
class TrackingMetrics:
    """Summary of a run; ``as_dict`` gives the ``tracking.*`` keys of metrics.json."""

    position_rmse_m: float
    id_switches: int
    false_tracks: int
    nees_mean: float
    id_persistence: float
    matched_fraction: float
    n_fish: int
    n_tracks: int

    def as_dict(self) -> dict[str, float | int]:
        """The figures under their ``tracking.`` names."""
        return {
            "tracking.position_rmse_m": self.position_rmse_m,
            "tracking.id_switches": self.id_switches,
            "tracking.false_tracks": self.false_tracks,
            "tracking.nees_mean": self.nees_mean,
            "tracking.id_persistence": self.id_persistence,
            "tracking.matched_fraction": self.matched_fraction,
            "tracking.n_fish": self.n_fish,
            "tracking.n_tracks": self.n_tracks,
        }


@dataclass
class TrackingMetricsAccumulator:
    """Collects matches between tracks and ground truth over a run.

    Attributes:
        match_distance_m: a track farther than this from a fish is not that fish, m.
        statuses: track statuses evaluated (tentative tracks are not yet claims).
    """

    match_distance_m: float = 0.3
    statuses: tuple[TrackStatus, ...] = (TrackStatus.CONFIRMED, TrackStatus.COASTING)
    _sq_err: list[float] = field(default_factory=list)
    _nees: list[float] = field(default_factory=list)
    _last_track: dict[int, int] = field(default_factory=dict)
    _fish_tracks: dict[int, set[int]] = field(default_factory=dict)
    _reported: Counter[int] = field(default_factory=Counter)
    _matched: Counter[int] = field(default_factory=Counter)
    _switches: int = 0
    _fish_times: int = 0
    _fish_matched: int = 0

    def add(self, tracks: FishTracks, fish_id: IntArray, fish_position_m: FloatArray) -> None:
        """Score the tracks of one time against the fish present then.

        Args:
            tracks: tracker output at some time.
            fish_id: (m,) ids of the fish present (in view, or however the caller scopes it).
            fish_position_m: (m, 3) their true (fin) positions at ``tracks.stamp_s``, world NED.
        """
        fish_id = np.asarray(fish_id, dtype=np.int64).reshape(-1)
        gt = np.asarray(fish_position_m, dtype=np.float64).reshape(-1, 3)
        if len(gt) != len(fish_id):
            raise ValueError(
                f"TrackingMetricsAccumulator.add: fish_position_m has {len(gt)} rows, "
                f"fish_id {len(fish_id)}"
            )
        keep = np.isin(tracks.status, [int(s) for s in self.statuses])
        tid = tracks.track_id[keep]
        pos = tracks.position_m[keep]
        cov = tracks.cov[keep, :3, :3]
        for t in tid:
            self._reported[int(t)] += 1
        self._fish_times += len(fish_id)
        if len(tid) == 0 or len(fish_id) == 0:
            return
        d = np.linalg.norm(pos[:, None, :] - gt[None, :, :], axis=2)
        cost = np.where(d <= self.match_distance_m, d, 1e6)
        r, c = linear_sum_assignment(cost)
        ok = cost[r, c] < 1e6
        for i, j in zip(r[ok], c[ok], strict=True):
            t, f = int(tid[i]), int(fish_id[j])
            e = pos[i] - gt[j]
            self._sq_err.append(float(e @ e))
            self._nees.append(float(e @ np.linalg.solve(cov[i], e)))
            self._matched[t] += 1
            self._fish_matched += 1
            if f in self._last_track and self._last_track[f] != t:
                self._switches += 1
            self._last_track[f] = t
            self._fish_tracks.setdefault(f, set()).add(t)

    def result(self) -> TrackingMetrics:
        """The figures so far (NaN where nothing was matched)."""
        n_fish = len(self._fish_tracks)
        one = sum(1 for s in self._fish_tracks.values() if len(s) == 1)
        false_tracks = sum(
            1 for t, n in self._reported.items() if self._matched.get(t, 0) < 0.5 * n
        )
        return TrackingMetrics(
            position_rmse_m=float(np.sqrt(np.mean(self._sq_err))) if self._sq_err else np.nan,
            id_switches=self._switches,
            false_tracks=false_tracks,
            nees_mean=float(np.mean(self._nees)) if self._nees else np.nan,
            id_persistence=one / n_fish if n_fish else np.nan,
            matched_fraction=self._fish_matched / self._fish_times if self._fish_times else np.nan,
            n_fish=n_fish,
            n_tracks=len(self._reported),
        )
