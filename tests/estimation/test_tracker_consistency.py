"""Consistency (NEES, NIS) and accuracy (CV vs IMM) on simulated fish with stereo noise."""

import numpy as np
import pytest
from est_simdata import (
    ObservationModel,
    camera_pose,
    nees_per_frame,
    observe,
    position_rmse,
    run_tracker,
    straight_swimmers,
    track_owner,
    turning_fish,
)
from scipy.stats import chi2

from estimation.config import TrackerConfig
from estimation.tracker import FishTracker

DT_S = 0.1  # 10 Hz perception
# Quiet swimmers: the truth is drawn from the white-acceleration model with this amplitude and
# the CV filter assumes the same, so NEES tests consistency, not tuning.
Q_STRAIGHT = 0.1


@pytest.fixture(scope="module")
def straight():
    rng = np.random.default_rng(11)
    truth = straight_swimmers(36, 6.0, DT_S, Q_STRAIGHT, rng)
    T = camera_pose()
    return truth, T, observe(truth, T, ObservationModel(), rng)


@pytest.fixture(scope="module")
def turning():
    rng = np.random.default_rng(12)
    truth = turning_fish(16, 10.0, DT_S, rng)
    T = camera_pose()
    return truth, T, observe(truth, T, ObservationModel(), rng)


def test_cv_nees_and_nis_inside_95_percent_bounds_on_straight_swimmers(straight):
    truth, T, frames = straight
    run = run_tracker(
        FishTracker(TrackerConfig(model="cv", accel_noise_m_s2=Q_STRAIGHT)), frames, T
    )
    nees, counts = nees_per_frame(run, truth, t_min_s=1.5)
    n = int(counts.min())
    lo, hi = chi2.ppf([0.025, 0.975], 6 * n) / n
    inside = np.mean((nees >= lo) & (nees <= hi))
    nis_frames = [v for v, t in zip(run.nis, truth.times_s, strict=True) if t >= 1.5]
    nis_mean = np.array([v.mean() for v in nis_frames])
    m = min(len(v) for v in nis_frames)
    nlo, nhi = chi2.ppf([0.025, 0.975], 3 * m) / m
    nis_inside = np.mean((nis_mean >= nlo) & (nis_mean <= nhi))
    print(
        f"CV straight: ANEES {nees.mean():.2f} (6 dof, 95% per-frame bounds [{lo:.2f}, {hi:.2f}] "
        f"for {n} fish), {100 * inside:.0f}% of frames inside; ANIS {nis_mean.mean():.2f} "
        f"(3 dof, bounds [{nlo:.2f}, {nhi:.2f}]), {100 * nis_inside:.0f}% of frames inside"
    )
    assert lo <= nees.mean() <= hi
    assert nlo <= nis_mean.mean() <= nhi
    assert inside >= 0.85
    assert nis_inside >= 0.85


def test_imm_not_worse_than_cv_on_straight_swimmers(straight):
    truth, T, frames = straight
    rmse = {
        m: position_rmse(run_tracker(FishTracker(TrackerConfig(model=m)), frames, T), truth, 1.5)
        for m in ("cv", "imm")
    }
    print(f"straight swimmers position RMSE: cv {rmse['cv']:.4f} m, imm {rmse['imm']:.4f} m")
    assert rmse["imm"] <= 1.2 * rmse["cv"]


def test_imm_clearly_better_than_cv_on_turning_fish(turning):
    """CV and IMM share the quiet-swimmer noise; the IMM adds the manoeuvring mode."""
    truth, T, frames = turning
    rmse, n_tracks = {}, {}
    for m in ("cv", "imm"):
        run = run_tracker(FishTracker(TrackerConfig(model=m)), frames, T)
        rmse[m] = position_rmse(run, truth, 1.5)
        n_tracks[m] = len(track_owner(run))
    print(
        f"turning fish ({truth.position_m.shape[0]} fish) position RMSE: cv {rmse['cv']:.4f} m "
        f"({n_tracks['cv']} tracks), imm {rmse['imm']:.4f} m ({n_tracks['imm']} tracks), "
        f"ratio {rmse['cv'] / rmse['imm']:.1f}"
    )
    assert rmse["imm"] < 0.5 * rmse["cv"]
    assert n_tracks["imm"] <= truth.position_m.shape[0] + 2
