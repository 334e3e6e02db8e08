"""A user's learned keypoint+matcher ONNX export behind the ``FeatureMatcher`` interface.

Two export layouts are read (the input names decide):

- **batched** (LightGlue-ONNX end-to-end pipelines, e.g. ALIKED/DISK + LightGlue): one input
  ``images [2, 1, H, W]`` (grey, float 0..1, left then right); outputs ``keypoints [2, K, 2]``
  (x, y in input pixels), ``matches [M, 3]`` (batch, index in image 0, index in image 1) and
  ``mscores [M]``.
- **pair** (SuperGlue-style outputs, e.g. XFeat or LightGlue wrappers): inputs
  ``image0 [1, 1, H0, W0]`` and ``image1 [1, 1, H1, W1]``; outputs ``keypoints0 [1, K0, 2]``,
  ``keypoints1 [1, K1, 2]``, ``matches0 [1, K0]`` (index in ``keypoints1`` or -1) and
  ``matching_scores0 [1, K0]``.

A fixed input size is honoured by resizing the patch and scaling the keypoints back; a dynamic
one takes the patch as it is (the batched layout pads both patches to one size). The matches
are returned unfiltered; the feature route keeps those inside the box, above the score
threshold and consistent with the rectified geometry.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from perception.features import PatchMatches
from perception.onnx_io import ModelError, describe_io, open_session

_BATCHED = {"images"}
_PAIR = {"image0", "image1"}


def _fixed(dim: Any) -> int | None:
    return dim if isinstance(dim, int) and dim > 0 else None


class OnnxMatcher:
    """Runs a learned matcher export on a rectified left patch and right strip."""

    def __init__(self, model_path: str | Path, threads: int = 2) -> None:
        self.path = str(model_path)
        self.session = open_session(self.path, threads)
        names = {i.name for i in self.session.get_inputs()}
        outs = {o.name for o in self.session.get_outputs()}
        if names == _BATCHED and {"keypoints", "matches", "mscores"} <= outs:
            self.layout = "batched"
        elif (
            names == _PAIR
            and {
                "keypoints0",
                "keypoints1",
                "matches0",
                "matching_scores0",
            }
            <= outs
        ):
            self.layout = "pair"
        else:
            raise ModelError(
                f"{self.path}: expected a matcher with input images[2,1,H,W] -> keypoints, "
                f"matches, mscores, or inputs image0, image1 -> keypoints0, keypoints1, "
                f"matches0, matching_scores0; found {describe_io(self.session)}"
            )
        self.inputs = {i.name: i.shape for i in self.session.get_inputs()}
        for name, shape in self.inputs.items():
            if len(shape) != 4 or _fixed(shape[1]) not in (None, 1):
                raise ModelError(
                    f"{self.path}: input {name}: expected [B, 1, H, W] grey, found {list(shape)}"
                )
        self.name = f"onnx:{Path(self.path).name}"

    def _prepare(
        self, img: NDArray[np.uint8], shape: Any, size_hw: tuple[int, int] | None = None
    ) -> tuple[NDArray[np.float32], float, float]:
        """(1, 1, h, w) float input and the x, y scale from patch to input pixels."""
        h0, w0 = img.shape
        fh, fw = _fixed(shape[2]), _fixed(shape[3])
        if fh is not None and fw is not None:
            resized = cv2.resize(img, (fw, fh), interpolation=cv2.INTER_AREA)
            x = resized.astype(np.float32)[None, None] / np.float32(255.0)
            return x, fw / w0, fh / h0
        H, W = size_hw if size_hw is not None else (h0, w0)
        canvas = np.zeros((H, W), dtype=np.float32)
        canvas[:h0, :w0] = img.astype(np.float32) / np.float32(255.0)
        return canvas[None, None], 1.0, 1.0

    def _run(self, feeds: dict[str, np.ndarray], names: list[str]) -> list[np.ndarray]:
        try:
            return [np.asarray(v) for v in self.session.run(names, feeds)]
        except Exception as exc:  # onnxruntime's own exception types
            raise ModelError(f"{self.path}: inference failed: {exc}") from None

    def match(
        self,
        left: NDArray[np.uint8],
        right: NDArray[np.uint8],
        x_offset_px: float,
        d_lo_px: float,
        d_hi_px: float,
        row_tolerance_px: float,
    ) -> PatchMatches:
        """Matches in patch pixels (geometry arguments unused: filtering happens afterwards)."""
        if self.layout == "batched":
            shape = self.inputs["images"]
            size = (max(left.shape[0], right.shape[0]), max(left.shape[1], right.shape[1]))
            if _fixed(shape[2]) is not None and _fixed(shape[3]) is not None:
                xl, sxl, syl = self._prepare(left, shape)
                xr, sxr, syr = self._prepare(right, shape)
            else:
                xl, sxl, syl = self._prepare(left, shape, size)
                xr, sxr, syr = self._prepare(right, shape, size)
            kp, mt, ms = self._run(
                {"images": np.concatenate([xl, xr], axis=0)}, ["keypoints", "matches", "mscores"]
            )
            if kp.ndim != 3 or kp.shape[0] != 2 or kp.shape[2] != 2:
                raise ModelError(f"{self.path}: keypoints: expected [2, K, 2], found {kp.shape}")
            if mt.ndim != 2 or mt.shape[1] != 3 or ms.shape != (mt.shape[0],):
                raise ModelError(
                    f"{self.path}: matches/mscores: expected [M, 3] and [M], "
                    f"found {list(mt.shape)} and {list(ms.shape)}"
                )
            k0, k1 = kp[0].astype(np.float64), kp[1].astype(np.float64)
            i0, i1 = mt[:, 1].astype(np.int64), mt[:, 2].astype(np.int64)
            score = ms.astype(np.float64)
        else:
            xl, sxl, syl = self._prepare(left, self.inputs["image0"])
            xr, sxr, syr = self._prepare(right, self.inputs["image1"])
            k0r, k1r, m0, s0 = self._run(
                {"image0": xl, "image1": xr},
                ["keypoints0", "keypoints1", "matches0", "matching_scores0"],
            )
            k0, k1 = k0r.reshape(-1, 2).astype(np.float64), k1r.reshape(-1, 2).astype(np.float64)
            m0 = m0.reshape(-1).astype(np.int64)
            s0 = s0.reshape(-1).astype(np.float64)
            if len(m0) != len(k0) or len(s0) != len(k0):
                raise ModelError(
                    f"{self.path}: matches0/matching_scores0: expected [1, {len(k0)}], "
                    f"found {len(m0)} and {len(s0)}"
                )
            i0 = np.flatnonzero(m0 >= 0)
            i1 = m0[i0]
            score = s0[i0]
        ok = (i0 >= 0) & (i0 < len(k0)) & (i1 >= 0) & (i1 < len(k1))
        if not ok.all():
            raise ModelError(f"{self.path}: matches: indices outside the keypoint lists")
        # Input pixel centres back to patch pixel centres (x_in = (x + 0.5) s - 0.5).
        pl = (k0[i0] + 0.5) / [sxl, syl] - 0.5
        pr = (k1[i1] + 0.5) / [sxr, syr] - 0.5
        return PatchMatches(pl, pr, score)
