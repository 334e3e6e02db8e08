"""The net pen (a vertical cylinder of net) and the water current inside it.

The current is a constant vector plus a slow variation: each horizontal component oscillates
sinusoidally with its own period and phase (tidal and wind-driven changes over minutes), and the
whole is seeded so that a run is reproducible. Time is an argument; nothing reads a clock.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fishaware.config import spec
from fishaware.frames import FloatArray


@dataclass(frozen=True, slots=True)
class PenConfig:
    """A cylindrical net pen (commercial-like defaults: 25 m radius, 20 m deep)."""

    centre_m: tuple[float, float] = spec((0.0, 0.0), doc="pen centre (north, east), m")
    radius_m: float = spec(25.0, 1.0, 200.0, "net radius, m")
    depth_m: float = spec(20.0, 1.0, 200.0, "net depth (bottom of the cylinder), m")


@dataclass(frozen=True, slots=True)
class CurrentConfig:
    """Water current: constant part plus a slow sinusoidal variation of the horizontal part."""

    mean_m_s: tuple[float, float, float] = spec(
        (0.05, 0.02, 0.0), doc="mean current (north, east, down), m/s"
    )
    variation_m_s: float = spec(0.03, 0.0, 2.0, "amplitude of the slow variation per axis, m/s")
    variation_period_s: float = spec(
        300.0, 1.0, 1e6, "period of the slow variation, s", lo_open=True
    )


class WaterCurrent:
    """The current at a given time (uniform over the pen).

    Args:
        cfg: current settings.
        rng: seeded generator for the phases of the variation.
    """

    def __init__(self, cfg: CurrentConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self._mean = np.asarray(cfg.mean_m_s, dtype=float)
        self._phase = rng.uniform(0.0, 2.0 * np.pi, size=2)
        # The two horizontal axes vary at slightly different rates so the direction wanders.
        self._omega = 2.0 * np.pi / cfg.variation_period_s * np.array([1.0, 0.77])

    def at(self, t_s: float) -> FloatArray:
        """(3,) current velocity in world NED at time ``t_s``, m/s."""
        v = self._mean.copy()
        v[:2] += self.cfg.variation_m_s * np.sin(self._omega * t_s + self._phase)
        return v
