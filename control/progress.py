"""Mission health: has the mission stopped progressing, and is the planner falling back too often.

Both are judged tick by tick on the loop's clock (``now_s`` is an argument), so the simulator and
a test drive them exactly as a live run does:

- ``StallMonitor``: a mission that advanced less than ``min_progress`` (a fraction of the
  mission) within ``timeout_s`` of flying has stalled. Only ticks where the controller flies the
  mission count (engaged, not yielding to a pilot or a fault: link, telemetry or perception
  lost); any other tick restarts the window, since a pause that is not the mission's is not a
  stall (nor does a pause clear a stall in force: only progress does). The stall says when
  its window began, when it was declared, and why, from what the controller decided over the
  window (e.g. ``yield 71 % of ticks, back_away 20 %``).
- ``FallbackRate``: the fraction of planning ticks in the last ``window_s`` whose plan was not
  sent (``PlanResult.ok`` False), with the statuses that caused it; a warning is raised while it
  is above ``warn_fraction`` and each episode is kept for the run's report.
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass, field

from fishaware.types import CommandKind


@dataclass(frozen=True, slots=True)
class Stall:
    """A mission that stopped progressing.

    Attributes:
        since_s: start of the window in which it did not advance, s (loop clock).
        at_s: when the stall was declared, s.
        progress: mission progress then, 0..1.
        excursion_m: distance from where the mission has the vehicle then, m (NaN: unknown).
        reason: one sentence: how long, and what the controller did over the window.
    """

    since_s: float
    at_s: float
    progress: float
    excursion_m: float
    reason: str

    def as_dict(self) -> dict[str, float | str]:
        """The stall as ``run.json`` keeps it."""
        return {
            "since_s": self.since_s,
            "at_s": self.at_s,
            "progress": self.progress,
            "excursion_m": self.excursion_m,
            "reason": self.reason,
        }


class StallMonitor:
    """Declares a stall when flying ``timeout_s`` advanced the mission less than ``min_progress``.

    Args:
        timeout_s: length of the window, s (0: never stall).
        min_progress: the least advance (fraction of the mission, 0..1) that counts as progress
            within the window.
    """

    def __init__(self, timeout_s: float, min_progress: float) -> None:
        self.timeout_s = timeout_s
        self.min_progress = min_progress
        self.stall: Stall | None = None
        self.stalls: list[Stall] = []
        self._mark: tuple[float, float] | None = None  # (time, progress) the window started at
        self._kinds: Counter[str] = Counter()

    def update(
        self,
        now_s: float,
        progress: float,
        flying: bool,
        kind: CommandKind,
        excursion_m: float = float("nan"),
    ) -> Stall | None:
        """Fold in one tick; returns the stall in force (None: progressing or not flying).

        Args:
            now_s: the tick's time, s.
            progress: mission progress after the tick, 0..1.
            flying: the controller flew the mission this tick (engaged, not complete, not
                yielding to a pilot or a fault).
            kind: what the tick decided (kept to say why a stall happened).
            excursion_m: distance from where the mission has the vehicle, m.
        """
        if self.timeout_s <= 0:
            return None
        if not flying:
            self._mark = None
            self._kinds.clear()
            return self.stall
        if self._mark is None:  # flying again after a pause (or at the start): a new window
            self._mark = (now_s, progress)
            self._kinds.clear()
            return self.stall  # a pause is no progress: a stall in force stays
        if progress >= self._mark[1] + self.min_progress:
            self._mark = (now_s, progress)
            self._kinds.clear()
            self.stall = None  # progressing (again)
            return None
        self._kinds[kind.value] += 1
        since_s = self._mark[0]
        if self.stall is None and now_s - since_s >= self.timeout_s:
            n = sum(self._kinds.values())
            what = ", ".join(f"{k} {100 * c / n:.0f} %" for k, c in self._kinds.most_common(3) if c)
            self.stall = Stall(
                since_s,
                now_s,
                progress,
                excursion_m,
                f"mission advanced less than {100 * self.min_progress:g} % in "
                f"{now_s - since_s:.0f} s (progress {100 * progress:.1f} %, "
                f"{excursion_m:.1f} m off its mission); ticks: {what}",
            )
            self.stalls.append(self.stall)
        return self.stall


@dataclass
class FallbackEpisode:
    """A stretch of time with the fallback fraction above the warning level."""

    start_s: float
    end_s: float | None = None
    max_fraction: float = 0.0
    statuses: dict[str, int] = field(default_factory=dict)

    def as_dict(self) -> dict[str, object]:
        """The episode as ``run.json`` keeps it."""
        return {
            "start_s": self.start_s,
            "end_s": self.end_s,
            "max_fraction": self.max_fraction,
            "statuses": dict(self.statuses),
        }


class FallbackRate:
    """The fraction of planning ticks whose plan fell back, over the last ``window_s``.

    Args:
        warn_fraction: warn above this fraction (0..1; 1: never).
        window_s: the window, s; no warning before a full window of planning has been seen.
    """

    def __init__(self, warn_fraction: float, window_s: float) -> None:
        self.warn_fraction = warn_fraction
        self.window_s = window_s
        self.episodes: list[FallbackEpisode] = []
        self._ticks: deque[tuple[float, str | None]] = deque()  # (time, failed status or None)
        self._first_s: float | None = None

    @property
    def warning(self) -> FallbackEpisode | None:
        """The episode in progress, if the fraction is above the warning level now."""
        if self.episodes and self.episodes[-1].end_s is None:
            return self.episodes[-1]
        return None

    def update(self, now_s: float, failed_status: str | None) -> float:
        """Fold in one planning tick; returns the fallback fraction over the window.

        Args:
            now_s: the tick's time, s.
            failed_status: the ``PlanStatus`` value of a plan that was not sent, else None.
        """
        if self._first_s is None:
            self._first_s = now_s
        self._ticks.append((now_s, failed_status))
        while self._ticks and self._ticks[0][0] <= now_s - self.window_s:
            self._ticks.popleft()
        failed = Counter(s for _, s in self._ticks if s is not None)
        fraction = sum(failed.values()) / len(self._ticks)
        full = now_s - self._first_s >= self.window_s
        episode = self.warning
        if full and fraction > self.warn_fraction:
            if episode is None:
                episode = FallbackEpisode(now_s)
                self.episodes.append(episode)
            if fraction >= episode.max_fraction:
                episode.max_fraction = fraction
                episode.statuses = dict(failed)
        elif episode is not None:
            episode.end_s = now_s
        return fraction

    def reset(self) -> None:
        """Forget the window (the planner was not running: pilot, fault, disengaged)."""
        episode = self.warning
        if episode is not None:
            episode.end_s = self._ticks[-1][0] if self._ticks else episode.start_s
        self._ticks.clear()
        self._first_s = None

    def describe(self) -> str:
        """The warning for the status line ("" when under the level)."""
        episode = self.warning
        if episode is None:
            return ""
        failed = Counter(s for _, s in self._ticks if s is not None)
        fraction = sum(failed.values()) / max(1, len(self._ticks))
        what = ", ".join(f"{s} {n}" for s, n in failed.most_common())
        return (
            f"planner fell back on {100 * fraction:.0f} % of the ticks in the last "
            f"{self.window_s:g} s ({what}), over the {100 * self.warn_fraction:g} % warning level"
        )
