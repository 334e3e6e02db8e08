"""The monocular route (the paper's DepthAnything pipeline, improved), with an online scale fit.

Føre et al. (2025, section 2.3.3) read a metric DepthAnything map (trained in air, NYU) at each
box centre, and found it badly scaled under water (Table 2: MAE 0.41 m, every case too far).
Here:

1. a user's monocular depth ONNX model runs on the left image (``OnnxDepthModel``); its output
   is either *inverse* depth up to scale and shift (relative DepthAnything/MiDaS) or *depth*
   (metric models, or relative depth);
2. each fin's value is read robustly: the median of the map over the fin's mask (or the inner
   part of its box), not one centre pixel;
3. an online scale-and-shift fit (``OnlineScaleFit``) maps the value to metres using the fins
   that the stereo routes measured in the same frames (``1/Z = s r + t`` for inverse output,
   ``Z = s r + t`` for depth), over a sliding time window, Huber-weighted so a few wrong stereo
   pairs do not bend it. Its relative RMS residual is reported and becomes each fin's depth
   sigma, so the monocular route stays usable, with an honest covariance, while the right image
   is lost or matching fails.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Protocol

import cv2
import numpy as np
from numpy.typing import NDArray

from fishaware.config import spec
from fishaware.frames import FloatArray, Frame
from fishaware.types import Detections, FishObservations
from perception.calibration import StereoCalibration
from perception.onnx_io import ModelError, describe_io, open_session
from perception.segment import mask_centroids, segment_detections
from perception.triangulation import body_length_from_fin, triangulate_rectified

OutputKind = Literal["inverse", "depth"]
_IMAGENET_MEAN = np.array([0.485, 0.456, 0.406], dtype=np.float32)
_IMAGENET_STD = np.array([0.229, 0.224, 0.225], dtype=np.float32)


@dataclass(frozen=True, slots=True)
class MonoDepthConfig:
    """Settings of the monocular route."""

    model_path: str = spec("", doc="monocular depth ONNX file")
    output: OutputKind = spec("inverse", doc="inverse (relative disparity) or depth (metric)")
    metric_without_fit: bool = spec(
        False, doc="depth output only: use the raw metres before the fit has enough pairs"
    )
    input_width_px: int = spec(518, 14, 4096, "model input width when dynamic, px")
    input_height_px: int = spec(518, 14, 4096, "model input height when dynamic, px")
    normalise: Literal["imagenet", "unit"] = spec(
        "imagenet", doc="RGB/255 then ImageNet mean/std (DepthAnything), or RGB/255 only"
    )
    read: Literal["mask", "box"] = spec("mask", doc="median over the fin mask or inner box")
    inner_box_frac: float = spec(0.6, 0.05, 1.0, "box read: central fraction of the box used")
    fit_window_s: float = spec(20.0, 0.1, 3600.0, "stereo pairs older than this are forgotten, s")
    fit_min_pairs: int = spec(6, 2, 10000, "pairs needed before the fit is used")
    fit_max_pairs: int = spec(2000, 10, 100000, "most pairs kept (oldest dropped)")
    huber_rel: float = spec(0.05, 0.001, 1.0, "Huber threshold of the fit, relative depth")
    sigma_rel_floor: float = spec(0.03, 0.0, 1.0, "floor of the relative depth sigma")
    sigma_rel_unfitted: float = spec(0.3, 0.0, 5.0, "relative depth sigma of raw metric output")
    sigma_pixel_px: float = spec(0.5, 0.01, 50.0, "std of the fin point's u and v, px")
    fin_height_bl: float = spec(0.20, 0.01, 1.0, "caudal-fin span as a fraction of body length")
    body_length_rel_sigma: float = spec(0.25, 0.0, 2.0, "relative std of the fin-based length")
    range_min_m: float = spec(0.2, 0.01, 100.0, "depths below this are rejected, m")
    range_max_m: float = spec(15.0, 0.1, 1000.0, "depths above this are rejected, m")
    threads: int = spec(2, 1, 64, "onnxruntime intra-op threads")


class DepthModel(Protocol):
    """Anything that turns a left image into a dense map (relative inverse depth or depth)."""

    name: str

    def infer(self, image: NDArray[np.uint8]) -> NDArray[np.float32]:
        """(h, w) map at the model's resolution, covering the whole image."""
        ...


class OnnxDepthModel:
    """A monocular depth ONNX export: ``[1, 3, H, W]`` in, ``[1, H, W]`` or ``[1, 1, H, W]`` out."""

    def __init__(self, model_path: str | Path, cfg: MonoDepthConfig | None = None) -> None:
        self.cfg = cfg or MonoDepthConfig()
        self.path = str(model_path)
        self.session = open_session(self.path, self.cfg.threads)
        ins, outs = self.session.get_inputs(), self.session.get_outputs()
        if len(ins) != 1 or len(ins[0].shape) != 4 or ins[0].shape[1] not in (3, "3"):
            raise ModelError(
                f"{self.path}: expected one input [1, 3, H, W], found {describe_io(self.session)}"
            )
        oshape = outs[0].shape
        if len(oshape) not in (3, 4) or (
            len(oshape) == 4 and isinstance(oshape[1], int) and oshape[1] != 1
        ):
            raise ModelError(
                f"{self.path}: expected an output [1, H, W] or [1, 1, H, W], "
                f"found {describe_io(self.session)}"
            )
        shape = ins[0].shape
        self.input_name = ins[0].name
        self.output_name = outs[0].name
        self.input_h = shape[2] if isinstance(shape[2], int) else self.cfg.input_height_px
        self.input_w = shape[3] if isinstance(shape[3], int) else self.cfg.input_width_px
        self.name = f"onnx:{Path(self.path).name}"

    def infer(self, image: NDArray[np.uint8]) -> NDArray[np.float32]:
        """The model's map (h, w) for a BGR or grey image, resized to the input (no padding)."""
        img = image if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        x = cv2.resize(img, (self.input_w, self.input_h), interpolation=cv2.INTER_AREA)
        x = x[..., ::-1].astype(np.float32) / np.float32(255.0)
        if self.cfg.normalise == "imagenet":
            x = (x - _IMAGENET_MEAN) / _IMAGENET_STD
        blob = np.ascontiguousarray(x.transpose(2, 0, 1)[None], dtype=np.float32)
        try:
            out = np.asarray(self.session.run([self.output_name], {self.input_name: blob})[0])
        except Exception as exc:  # onnxruntime's own exception types
            raise ModelError(f"{self.path}: inference failed: {exc}") from None
        if out.ndim == 4 and out.shape[:2] == (1, 1):
            out = out[0, 0]
        elif out.ndim == 3 and out.shape[0] == 1:
            out = out[0]
        else:
            raise ModelError(f"{self.path}: expected [1, H, W] or [1, 1, H, W], found {out.shape}")
        return np.asarray(out, dtype=np.float32)


def read_fin_values(
    depth_map: NDArray[np.float32],
    image_hw: tuple[int, int],
    dets: Detections,
    masks: tuple[NDArray[np.bool_], ...] | None,
    inner_box_frac: float,
) -> FloatArray:
    """(n,) median of the map over each fin's mask (or its inner box), NaN where nothing valid.

    Raw pixel centres ``x`` map to the map's pixel centres ``(x + 0.5) w / W - 0.5`` (nearest).
    """
    H, W = image_hw
    h, w = depth_map.shape
    sx, sy = w / W, h / H
    out = np.full(len(dets), np.nan)
    boxes = dets.box_int_px
    for i in range(len(dets)):
        x1, y1 = int(boxes[i, 0]), int(boxes[i, 1])
        if masks is not None and masks[i].size and masks[i].any():
            ys, xs = np.nonzero(masks[i])
            xs, ys = xs + x1, ys + y1
        else:
            bx1, by1, bx2, by2 = dets.xyxy_px[i]
            cx, cy = 0.5 * (bx1 + bx2), 0.5 * (by1 + by2)
            hw = 0.5 * inner_box_frac * max(bx2 - bx1, 1.0)
            hh = 0.5 * inner_box_frac * max(by2 - by1, 1.0)
            xr = np.arange(int(np.ceil(cx - hw)), int(np.floor(cx + hw)) + 1)
            yr = np.arange(int(np.ceil(cy - hh)), int(np.floor(cy + hh)) + 1)
            gx, gy = np.meshgrid(xr, yr)
            xs, ys = gx.ravel(), gy.ravel()
        mx = np.clip(np.rint((xs + 0.5) * sx - 0.5), 0, w - 1).astype(np.int64)
        my = np.clip(np.rint((ys + 0.5) * sy - 0.5), 0, h - 1).astype(np.int64)
        inside = (xs >= 0) & (xs < W) & (ys >= 0) & (ys < H)
        vals = depth_map[my[inside], mx[inside]]
        vals = vals[np.isfinite(vals)]
        if len(vals):
            out[i] = float(np.median(vals))
    return out


@dataclass(frozen=True, slots=True)
class ScaleFit:
    """A scale-and-shift map from model values to metres.

    Attributes:
        output: ``inverse`` (``1/Z = scale r + shift``) or ``depth`` (``Z = scale r + shift``).
        scale, shift: the fitted coefficients.
        n_pairs: pairs used.
        rms_rel_residual: RMS of ``(Z_fit - Z_stereo) / Z_stereo`` over the pairs (Huber
            weights not applied: the plain residual a user would compute).
        median_rel_residual: median of the absolute relative residuals.
        ok: a fit exists (enough pairs, a non-degenerate spread).
    """

    output: OutputKind
    scale: float
    shift: float
    n_pairs: int
    rms_rel_residual: float
    median_rel_residual: float
    ok: bool

    def depth_m(self, raw: FloatArray) -> FloatArray:
        """Depths (m) of model values (NaN where the map gives no positive depth)."""
        r = np.asarray(raw, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.output == "inverse":
                inv = self.scale * r + self.shift
                return np.where(inv > 0, 1.0 / inv, np.nan)
            z = self.scale * r + self.shift
            return np.where(z > 0, z, np.nan)

    @staticmethod
    def none(output: OutputKind) -> ScaleFit:
        """No fit yet."""
        return ScaleFit(output, float("nan"), float("nan"), 0, float("nan"), float("nan"), False)


def fit_scale_shift(
    raw: FloatArray,
    depth_m: FloatArray,
    output: OutputKind,
    huber_rel: float = 0.05,
    min_pairs: int = 2,
    iterations: int = 10,
) -> ScaleFit:
    """Huber-weighted least squares of the monocular values onto stereo depths.

    For ``inverse`` the fit is linear in ``1/Z`` and the residual of pair i is weighted by Z_i
    so that it measures relative depth error (``d(1/Z) Z = -dZ/Z``); for ``depth`` residuals
    are divided by Z for the same reason. IRLS with Huber weights at ``huber_rel``.
    """
    r = np.asarray(raw, dtype=np.float64).reshape(-1)
    z = np.asarray(depth_m, dtype=np.float64).reshape(-1)
    ok = np.isfinite(r) & np.isfinite(z) & (z > 0)
    r, z = r[ok], z[ok]
    if len(r) < min_pairs or float(np.ptp(r)) <= 1e-12 * max(float(np.abs(r).max()), 1.0):
        return ScaleFit.none(output)
    y = 1.0 / z if output == "inverse" else z
    base = z if output == "inverse" else 1.0 / z  # makes residuals relative depth errors
    A = np.column_stack([r, np.ones_like(r)])
    w: FloatArray = np.ones_like(r)
    coef: FloatArray = np.zeros(2)
    for _ in range(iterations):
        sw = np.sqrt(w) * base
        coef = np.asarray(np.linalg.lstsq(A * sw[:, None], y * sw, rcond=None)[0], np.float64)
        rel = (A @ coef - y) * base
        a = np.abs(rel)
        w = np.where(a <= huber_rel, 1.0, huber_rel / np.maximum(a, 1e-12))
    fit = ScaleFit(output, float(coef[0]), float(coef[1]), len(r), 0.0, 0.0, True)
    zf = fit.depth_m(r)
    rel_err = (zf - z) / z
    rel_err = np.where(np.isfinite(rel_err), rel_err, 1.0)
    return ScaleFit(
        output,
        fit.scale,
        fit.shift,
        len(r),
        float(np.sqrt(np.mean(rel_err**2))),
        float(np.median(np.abs(rel_err))),
        True,
    )


class OnlineScaleFit:
    """The scale fit over a sliding time window of (model value, stereo depth) pairs."""

    def __init__(self, cfg: MonoDepthConfig) -> None:
        self.cfg = cfg
        self._pairs: deque[tuple[float, float, float]] = deque(maxlen=cfg.fit_max_pairs)
        self.fit = ScaleFit.none(cfg.output)

    def update(self, raw: FloatArray, depth_m: FloatArray, now_s: float) -> ScaleFit:
        """Add this frame's pairs, forget those older than the window, and refit."""
        for rv, zv in zip(np.ravel(raw), np.ravel(depth_m), strict=True):
            if np.isfinite(rv) and np.isfinite(zv) and zv > 0:
                self._pairs.append((now_s, float(rv), float(zv)))
        while self._pairs and self._pairs[0][0] < now_s - self.cfg.fit_window_s:
            self._pairs.popleft()
        if len(self._pairs) < self.cfg.fit_min_pairs:
            self.fit = ScaleFit.none(self.cfg.output)
            return self.fit
        arr = np.asarray(self._pairs)
        self.fit = fit_scale_shift(
            arr[:, 1], arr[:, 2], self.cfg.output, self.cfg.huber_rel, self.cfg.fit_min_pairs
        )
        return self.fit

    def __len__(self) -> int:
        return len(self._pairs)


def stereo_depth_for_detections(
    calib: StereoCalibration, left: Detections, stereo: FishObservations
) -> FloatArray:
    """(n,) stereo depth Z of each left detection, NaN where no stereo fin falls in its box.

    Each stereo fin is projected into the raw left image and given to the smallest box that
    contains it (ties: nearest centre), one fin per box.
    """
    out = np.full(len(left), np.nan)
    if len(stereo) == 0 or len(left) == 0:
        return out
    px = calib.project(stereo.position_m, Frame.CAM_LEFT_OPTICAL)
    b = left.xyxy_px
    area = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    for (u, v), z in zip(px, stereo.position_m[:, 2], strict=True):
        inside = (b[:, 0] - 1 <= u) & (u <= b[:, 2] + 1) & (b[:, 1] - 1 <= v) & (v <= b[:, 3] + 1)
        cand = np.flatnonzero(inside & ~np.isfinite(out))
        if len(cand) == 0:
            continue
        c = left.centre_px[cand]
        key = area[cand] + 1e-3 * np.hypot(c[:, 0] - u, c[:, 1] - v)
        out[cand[int(np.argmin(key))]] = z
    return out


@dataclass(frozen=True, slots=True)
class MonoStats:
    """What the monocular route read and fitted in one frame (n left detections).

    Attributes:
        raw: (n,) robust model value of each fin.
        stereo_depth_m: (n,) stereo depth paired with it (NaN where none).
        fit: the scale fit used for this frame's depths.
        left_index: (m,) the left detection behind each observation row.
    """

    raw: FloatArray
    stereo_depth_m: FloatArray
    fit: ScaleFit
    left_index: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))


class MonoDepth:
    """The monocular route: ``process(left_image, left, stereo, now_s)``."""

    name = "mono"

    def __init__(
        self,
        calib: StereoCalibration,
        cfg: MonoDepthConfig | None = None,
        model: DepthModel | None = None,
    ) -> None:
        self.calib = calib
        self.cfg = cfg or MonoDepthConfig()
        if model is None:
            if not self.cfg.model_path:
                raise ValueError("model_path: expected a monocular depth ONNX file, found ''")
            model = OnnxDepthModel(self.cfg.model_path, self.cfg)
        self.model = model
        self.scale_fit = OnlineScaleFit(self.cfg)

    def process(
        self,
        left_image: NDArray[np.uint8],
        left: Detections,
        stereo: FishObservations | None,
        now_s: float,
    ) -> tuple[FishObservations, MonoStats]:
        """Observations of every left detection with a usable depth, and what was fitted.

        Args:
            left_image: the raw left image.
            left: left detections (masks used when present).
            stereo: the same frame's stereo observations (any stereo route), or None when the
                right image was lost; they update the scale fit before it is applied.
            now_s: the frame stamp, s (drives the fit's window).
        """
        cfg, calib = self.cfg, self.calib
        n = len(left)
        if n == 0:
            return FishObservations.empty(left.stamp_s), MonoStats(
                np.zeros(0), np.zeros(0), self.scale_fit.fit
            )
        dmap = self.model.infer(left_image)
        masks = None
        if cfg.read == "mask":
            masks = left.masks if left.masks is not None else segment_detections(left_image, left)
        raw = read_fin_values(dmap, left_image.shape[:2], left, masks, cfg.inner_box_frac)
        zs = np.full(n, np.nan)
        if stereo is not None:
            zs = stereo_depth_for_detections(calib, left, stereo)
            self.scale_fit.update(raw, zs, now_s)
        fit = self.scale_fit.fit
        if fit.ok:
            z = fit.depth_m(raw)
            rel = max(fit.rms_rel_residual, cfg.sigma_rel_floor)
        elif cfg.output == "depth" and cfg.metric_without_fit:
            z = np.where(raw > 0, raw, np.nan)
            rel = cfg.sigma_rel_unfitted
        else:
            return FishObservations.empty(left.stamp_s), MonoStats(raw, zs, fit)
        z = np.where((z >= cfg.range_min_m) & (z <= cfg.range_max_m), z, np.nan)
        keep = np.flatnonzero(np.isfinite(z))
        sel = left.select(keep)
        pts_raw = (
            mask_centroids(sel, tuple(masks[i] for i in keep))
            if masks is not None
            else sel.centre_px
        )
        pts = calib.rectify_points(pts_raw, Frame.CAM_LEFT_OPTICAL)
        # Depth -> the disparity that gives it, so triangulation's Jacobian carries the sigma:
        # sigma_Z / Z = sigma_d / d.
        d = calib.disparity_px(z[keep])
        d0 = d - (calib.cx1_px - calib.cx2_px)
        p, cov = triangulate_rectified(calib, pts[:, 0], pts[:, 1], d, cfg.sigma_pixel_px, rel * d0)
        boxes = calib.rectify_boxes(sel.xyxy_px, Frame.CAM_LEFT_OPTICAL)
        bl, bl_sigma = body_length_from_fin(
            calib, boxes[:, 3] - boxes[:, 1], p[:, 2], cfg.fin_height_bl, cfg.body_length_rel_sigma
        )
        obs = FishObservations(
            left.stamp_s,
            Frame.CAM_LEFT_OPTICAL,
            p,
            cov,
            sel.track_id,
            bl,
            bl_sigma,
            sel.gt_fish_id,
        )
        return obs, MonoStats(raw, zs, fit, keep.astype(np.int64))
