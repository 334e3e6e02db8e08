"""The ``Detector`` protocol and the ground-truth-driven detector for rendered recordings.

A detector turns one image into ``Detections`` (raw pixels, masks cropped to ``box_int_px``).
The ONNX detector (``perception.onnx_detector``) runs a user's Ultralytics export; the
simulator's observation model plugs in through the same protocol; and ``GroundTruthDetector``
replays the boxes stored with a rendered recording (``ground_truth.jsonl``), optionally with
box jitter, so the offline tool runs on rendered data without a model and says so.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from fishaware.frames import Frame
from fishaware.types import Detections

GROUND_TRUTH_FILE = "ground_truth.jsonl"


class Detector(Protocol):
    """Anything that finds fins in one image."""

    name: str

    def detect(self, image: NDArray[np.uint8], stamp_s: float, camera: Frame) -> Detections:
        """Detections in ``image`` (taken at ``stamp_s`` by ``camera``)."""
        ...


def _key(stamp_s: float) -> int:
    return round(stamp_s * 1e6)


class GroundTruthDetector:
    """Boxes from a rendered recording's ground truth, with optional Gaussian edge jitter.

    Each record (one JSON object per line of ``ground_truth.jsonl``) has ``index``, ``stamp_s``
    and, per camera (``left``/``right``), ``fish_id`` (n,) and ``xyxy_px`` (n, 4) of the fins
    that are visible enough to detect. Jitter moves every box edge by ``N(0, jitter x size)``,
    seeded by ``seed``, the frame index and the camera, so runs are reproducible.
    """

    name = "ground-truth boxes (rendered recording; no detector model)"

    def __init__(self, records: list[dict[str, Any]], box_jitter_frac: float = 0.0, seed: int = 0):
        if not 0.0 <= box_jitter_frac <= 0.5:
            raise ValueError(f"box_jitter_frac: expected 0-0.5, found {box_jitter_frac}")
        self.box_jitter_frac = box_jitter_frac
        self.seed = seed
        self._by_stamp = {_key(float(r["stamp_s"])): r for r in records}

    @staticmethod
    def load(path: str | Path, box_jitter_frac: float = 0.0, seed: int = 0) -> GroundTruthDetector:
        """Read ``ground_truth.jsonl`` (or the directory that holds it)."""
        p = Path(path)
        if p.is_dir():
            p = p / GROUND_TRUTH_FILE
        records = []
        for i, line in enumerate(p.read_text(encoding="utf-8").splitlines()):
            if not line.strip():
                continue
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError as exc:
                raise ValueError(f"{p}: line {i + 1}: expected JSON, found {exc.msg}") from None
        return GroundTruthDetector(records, box_jitter_frac, seed)

    def record(self, stamp_s: float) -> dict[str, Any] | None:
        """The ground-truth record of the frame at ``stamp_s``, if any."""
        return self._by_stamp.get(_key(stamp_s))

    def detect(self, image: NDArray[np.uint8], stamp_s: float, camera: Frame) -> Detections:
        """The stored boxes of ``camera`` at ``stamp_s`` (empty if the frame has none)."""
        rec = self.record(stamp_s)
        side = "left" if camera == Frame.CAM_LEFT_OPTICAL else "right"
        if rec is None or not rec.get(side, {}).get("fish_id"):
            return Detections.empty(stamp_s, camera)
        ids = np.asarray(rec[side]["fish_id"], dtype=np.int64)
        boxes = np.asarray(rec[side]["xyxy_px"], dtype=np.float64).reshape(-1, 4)
        if self.box_jitter_frac > 0:
            rng = np.random.default_rng([self.seed, int(rec.get("index", 0)), int(side == "right")])
            size = np.tile(boxes[:, 2:] - boxes[:, :2], 2)
            boxes = boxes + rng.normal(0.0, self.box_jitter_frac, boxes.shape) * size
            lo = np.minimum(boxes[:, :2], boxes[:, 2:] - 1.0)
            boxes[:, :2] = lo
        H, W = image.shape[:2]
        boxes[:, [0, 2]] = np.clip(boxes[:, [0, 2]], -0.5, W - 0.5)
        boxes[:, [1, 3]] = np.clip(boxes[:, [1, 3]], -0.5, H - 0.5)
        n = len(ids)
        return Detections(
            stamp_s,
            camera,
            boxes,
            np.ones(n),
            np.zeros(n, np.int64),
            -np.ones(n, np.int64),
            None,
            ids,
        )
