"""Tracker step time for 50 and 200 fish: batched numpy vs one filterpy KalmanFilter per fish.

Rows:
- ``filter``: predict + Joseph update of every fish (the part filterpy does), batched vs looped;
- ``tracker cv`` / ``tracker imm``: a whole ``FishTracker.step`` (world transform, gating,
  Hungarian association, update, lifecycle, output), against the filterpy loop that does only
  predict + update, so the ratio understates the batched filter's advantage.

Run: ``.venv/bin/python benchmarks/bench_estimation.py``
"""

from __future__ import annotations

import time

import numpy as np
from filterpy.kalman import KalmanFilter

from estimation.config import TrackerConfig
from estimation.kalman import H_POSITION, cv_process_noise, cv_transition, kf_predict, kf_update
from estimation.tracker import FishTracker
from fishaware.frames import Frame
from fishaware.pose import Pose
from fishaware.types import FishObservations

DT_S = 0.1
STEPS = 60


def _scene(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p0 = np.column_stack(
        [rng.uniform(-3, 3, n), rng.uniform(-2, 2, n), rng.uniform(1.0, 6.0, n)]
    )  # optical frame, fish at least ~0.25 m apart on average
    v = rng.normal(0.0, 0.3, (n, 3))
    cov = np.tile(np.diag([1e-4, 1e-4, 9e-4]), (n, 1, 1))
    return p0, v, cov


def _time(fn, repeats: int = 3) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best / STEPS


def bench(n: int) -> dict[str, float]:
    rng = np.random.default_rng(n)
    p0, v, cov = _scene(n, rng)
    zs = [p0 + v * DT_S * k + rng.normal(0, 0.01, (n, 3)) for k in range(STEPS)]
    F, Q = cv_transition(DT_S), cv_process_noise(DT_S, 0.2)

    def batched() -> None:
        x = np.zeros((n, 6))
        x[:, :3] = zs[0]
        P = np.tile(np.eye(6), (n, 1, 1))
        for z in zs:
            x, P = kf_predict(x, P, F, Q)
            x, P, _, _ = kf_update(x, P, z, cov)

    def looped() -> None:
        kfs = []
        for i in range(n):
            kf = KalmanFilter(dim_x=6, dim_z=3)
            kf.x = np.concatenate([zs[0][i], np.zeros(3)])
            kf.F, kf.Q, kf.H = F, Q, H_POSITION
            kfs.append(kf)
        for z in zs:
            for i, kf in enumerate(kfs):
                kf.predict()
                kf.update(z[i], R=cov[i])

    T = Pose.identity(Frame.WORLD_NED, Frame.CAM_LEFT_OPTICAL)
    frames = [
        FishObservations(
            DT_S * k,
            Frame.CAM_LEFT_OPTICAL,
            z,
            cov,
            np.arange(n),
            np.full(n, np.nan),
            np.full(n, np.nan),
        )
        for k, z in enumerate(zs)
    ]

    def tracker(model: str) -> None:
        tr = FishTracker(TrackerConfig(model=model))  # type: ignore[arg-type]
        for obs in frames:
            tr.step(obs, T, obs.stamp_s)

    return {
        "filter batched": _time(batched),
        "filterpy per fish": _time(looped),
        "tracker cv": _time(lambda: tracker("cv")),
        "tracker imm": _time(lambda: tracker("imm")),
    }


def main() -> None:
    print(f"step time per frame (best of 3 runs of {STEPS} frames), ms")
    print(
        f"{'fish':>5} {'filter batched':>15} {'filterpy/fish':>14} {'ratio':>7} "
        f"{'tracker cv':>11} {'ratio':>7} {'tracker imm':>12} {'ratio':>7}"
    )
    for n in (50, 200):
        r = bench(n)
        fp = r["filterpy per fish"]
        print(
            f"{n:>5} {1e3 * r['filter batched']:>15.3f} {1e3 * fp:>14.3f} "
            f"{fp / r['filter batched']:>6.1f}x {1e3 * r['tracker cv']:>11.3f} "
            f"{fp / r['tracker cv']:>6.1f}x {1e3 * r['tracker imm']:>12.3f} "
            f"{fp / r['tracker imm']:>6.1f}x"
        )


if __name__ == "__main__":
    main()
