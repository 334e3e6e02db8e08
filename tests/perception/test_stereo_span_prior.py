"""The fin-span prior in the stereo association keeps dense-school pairs right.

In a school swimming at the vehicle (~140 fins per image) many fins share an epipolar row; by
geometry alone a wrong partner there gives a ghost fish at the wrong range. The pair's own
disparity and box height imply a fin span, which the prior (the stock's expected span) checks.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from perception.calibration import StereoCalibration
from perception.runner import PerceptionConfig
from perception.stereo import associate
from sim_tests.sil import CASES, case_scenario
from sim_tests.world import World


def _pairs(span_prior_m: float) -> tuple[int, int, int]:
    # the school as spawned, before it parts round the vehicle: ~140 fins per image
    cfg = dataclasses.replace(case_scenario(CASES["school_at_vehicle"]), settle_s=0.0)
    calib = StereoCalibration.from_rig(cfg.rig)
    stereo = dataclasses.replace(PerceptionConfig().depth.stereo, fin_span_prior_m=span_prior_m)
    world = World(cfg, 0)
    pairs = wrong = both = 0
    for k in range(50):
        world.step_environment(0.1)
        if k < 30 or k % 2:
            continue
        dets = world.observe()
        m = associate(calib, dets.left, dets.right, stereo)
        gl = dets.left.gt_fish_id[m.left_index]
        gr = dets.right.gt_fish_id[m.right_index]
        pairs += len(m)
        wrong += int(np.count_nonzero(gl != gr))
        seen = dets.left.gt_fish_id[dets.left.gt_fish_id >= 0]
        both += len(np.intersect1d(seen, dets.right.gt_fish_id))
    return pairs, wrong, both


def test_span_prior_removes_wrong_pairs_in_a_dense_school():
    default = PerceptionConfig().depth.stereo.fin_span_prior_m
    p0, w0, b0 = _pairs(0.0)
    p1, w1, b1 = _pairs(default)
    print(
        f"geometry only: {p0} pairs, {w0 / p0:.1%} wrong, {(p0 - w0) / b0:.1%} of fins seen in "
        f"both images matched right; with the {default} m span prior: {p1} pairs, "
        f"{w1 / p1:.2%} wrong, {(p1 - w1) / b1:.1%} right"
    )
    assert b0 == b1  # the same frames
    assert w0 / p0 > 0.05  # the case is hard for geometry alone
    assert w1 / p1 < 0.01
    assert (p1 - w1) / b1 >= (p0 - w0) / b0  # no right pair lost for it
    assert (p1 - w1) / b1 > 0.95
