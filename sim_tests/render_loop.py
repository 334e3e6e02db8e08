"""Rendered images through the full image pipeline, inside the simulated closed loop.

Each perception frame renders the fish near the camera into both images of the calibration
(``sim_tests.render``), and runs ``perception.runner.Perception`` on the pair: ByteTrack,
stereo association and SegmentDepth with the in-box segmentation and sub-pixel NCC refinement.
The detector is the ground-truth detector of rendered recordings (boxes of the fins visible
enough to detect), standing in for a trained model, which this project does not ship.

Rendering a 1920x1200 pair of a dense school costs seconds on a busy 2-core machine, so the
loop renders at half resolution (same field of view, so the same geometry) every
``render_every``-th camera frame (default 10: 2.5 Hz at 25 fps) and only the fish within
``max_range_m``; sim time is unaffected (the lockstep clock waits for it).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from fishaware.types import FishObservations
from perception.calibration import StereoCalibration
from perception.detector import GroundTruthDetector
from perception.routes import RoutesConfig
from perception.runner import Perception, PerceptionConfig
from sim_tests.render import WaterOptics, render_stereo, to_record
from sim_tests.world import World


class RenderedPerception:
    """Render the world's fish and run the image pipeline on the pair."""

    def __init__(
        self,
        world: World,
        calib: StereoCalibration,
        cfg: PerceptionConfig,
        render_every: int = 10,
        max_range_m: float = 6.0,
        scale: float = 0.5,
        routes: RoutesConfig | None = None,
    ) -> None:
        self.world = world
        if scale != 1.0:  # same field of view at a lower resolution: the same geometry, cheaper
            rig = world.cfg.rig
            calib = StereoCalibration.from_rig(
                dataclasses.replace(
                    rig,
                    image_width_px=round(rig.image_width_px * scale),
                    image_height_px=round(rig.image_height_px * scale),
                )
            )
        self.calib = calib
        self.cfg = cfg
        self.render_every = max(1, render_every)
        self.max_range_m = max_range_m
        vis = world.cfg.observation.visibility_m
        self.water = WaterOptics.clear() if vis >= 5.0 else WaterOptics.turbid()
        self.rng = np.random.default_rng(world.seed + 31337)
        # cfg.route picks the depth route; routes names its models (perception_routes).
        self.perception = Perception(calib, GroundTruthDetector([]), cfg, routes)
        self.frames = 0
        self.rendered = 0

    def observe(self, t: float) -> FishObservations | None:
        """Observations of the frame at ``t`` (None for frames that are not rendered)."""
        self.frames += 1
        if (self.frames - 1) % self.render_every:
            return None
        w = self.world
        T_world_cam = w.vehicle.pose() @ w.cfg.rig.T_body_cam()
        s = w.school
        p_cam = T_world_cam.inverse().apply(s.centre_m)
        near = (p_cam[:, 2] > 0.1) & (np.linalg.norm(p_cam, axis=1) < self.max_range_m)
        idx = np.flatnonzero(near)
        out = render_stereo(
            self.calib,
            T_world_cam,
            s.centre_m[idx],
            s.direction[idx],
            s.body_length_m[idx],
            s.fish_id[idx],
            self.water,
            self.rng,
            stamp_s=t,
            index=self.rendered,
        )
        self.rendered += 1
        # this frame's ground truth only: the detector sees the boxes a good detector would
        self.perception.detector = GroundTruthDetector([to_record(out)])
        return self.perception.step(out.frame).observations
