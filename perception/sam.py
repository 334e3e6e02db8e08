"""Box-prompted SAM-class masks (SAM, MobileSAM, EfficientSAM ONNX exports) that never stall.

The paper prompted SAM ViT-B with each fin box (Føre et al. 2025, section 2.3.4). A SAM-class
model is two graphs: an image **encoder** (the expensive part: MobileSAM's ~0.8 s per image on
this CPU, ViT-B much more) that turns the image into ``image_embeddings [1, 256, 64, 64]``, and
a light prompt **decoder** run once per box. The layouts read here are those of the official
``segment_anything`` ONNX export and its MobileSAM/EfficientSAM ports:

- encoder: input ``images`` or ``image`` ``[1, 3, S, S]`` (S = 1024 usually; RGB, the longest
  side resized to S, normalised by SAM's pixel mean/std, zero-padded right and bottom);
  output ``image_embeddings [1, 256, 64, 64]``;
- decoder: ``image_embeddings``, ``point_coords [1, N, 2]`` (in the S-scaled frame),
  ``point_labels [1, N]``, ``mask_input [1, 1, 256, 256]``, ``has_mask_input [1]``,
  ``orig_im_size [2]`` (H, W) -> ``masks [1, M, H, W]`` (logits, > 0 is the object),
  ``iou_predictions [1, M]``, ``low_res_masks [1, M, 256, 256]``. A box is two points, the
  top-left with label 2 and the bottom-right with label 3.

``SamSegmenter`` schedules the encoder so the pipeline keeps its rate: ``async`` runs it on a
background thread on the newest frame it was handed (older pending frames are dropped);
``every_n`` runs it inline on selected frames. Each frame's boxes are decoded with the newest
embedding that is still valid (younger than ``max_embedding_age_s`` and from an image that
has not changed more than ``max_image_change`` since). Fish move while the camera may not, so
validity is also checked per box: a box is decoded from the embedding only if its region of a
quarter-resolution grey copy changed less than ``max_box_change`` since the embedding's image
(the fin has not moved), and at most ``max_decoded_boxes`` boxes (the largest, i.e. nearest)
are decoded per frame, because the decoder costs per box. Every other box gets the weight-free
in-box segmentation (``perception.segment``), and the result says which boxes got which.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from fishaware.config import spec
from fishaware.types import Detections
from perception.onnx_io import ModelError, describe_io, open_session
from perception.segment import segment_detections

_PIXEL_MEAN = np.array([123.675, 116.28, 103.53], dtype=np.float32)
_PIXEL_STD = np.array([58.395, 57.12, 57.375], dtype=np.float32)
_DECODER_INPUTS = {
    "image_embeddings",
    "point_coords",
    "point_labels",
    "mask_input",
    "has_mask_input",
    "orig_im_size",
}
_SMALL_SCALE = 0.25  # the change tests compare quarter-resolution grey images


@dataclass(frozen=True, slots=True)
class SamConfig:
    """Settings of the SAM-class segmenter."""

    encoder_path: str = spec("", doc="image encoder ONNX file")
    decoder_path: str = spec("", doc="prompt decoder ONNX file")
    schedule: Literal["async", "every_n"] = spec(
        "async", doc="encoder on a background thread, or inline every n-th frame"
    )
    every_n_frames: int = spec(10, 1, 10000, "every_n: encode one frame in this many")
    max_embedding_age_s: float = spec(1.5, 0.0, 3600.0, "older embeddings are not used, s")
    max_image_change: float = spec(
        12.0, 0.0, 255.0, "embedding reused only while the whole image changed less (mean DN)"
    )
    max_box_change: float = spec(
        6.0, 0.0, 255.0, "a box is decoded only while its region changed less (mean DN)"
    )
    max_decoded_boxes: int = spec(
        4, 0, 10000, "most boxes decoded per frame (largest first); the rest in-box segmented"
    )
    mask_threshold: float = spec(0.0, -100.0, 100.0, "mask logit threshold")
    fallback: Literal["classical", "empty"] = spec(
        "classical", doc="masks without a valid embedding: in-box segmentation, or empty"
    )
    threads: int = spec(2, 1, 64, "onnxruntime intra-op threads")


@dataclass(frozen=True, slots=True)
class Embedding:
    """An encoder result and what it is valid for.

    Attributes:
        value: (1, 256, h, w) float32 image embedding.
        stamp_s: stamp of the image it was computed from, s.
        image_hw: that image's (H, W), px.
        small: quarter-resolution float32 grey copy of that image, for the change tests.
    """

    value: NDArray[np.float32]
    stamp_s: float
    image_hw: tuple[int, int]
    small: NDArray[np.float32]


def _small(image: NDArray[np.uint8]) -> NDArray[np.float32]:
    g = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    H, W = g.shape
    size = (max(1, round(W * _SMALL_SCALE)), max(1, round(H * _SMALL_SCALE)))
    return np.asarray(cv2.resize(g, size, interpolation=cv2.INTER_AREA), dtype=np.float32)


class SamEncoder:
    """The image encoder: ``encode(image, stamp_s) -> Embedding``."""

    def __init__(self, path: str | Path, threads: int = 2) -> None:
        self.path = str(path)
        self.session = open_session(self.path, threads)
        ins = self.session.get_inputs()
        if len(ins) != 1 or ins[0].name not in ("images", "image") or len(ins[0].shape) != 4:
            raise ModelError(
                f"{self.path}: expected one encoder input images/image [1, 3, S, S], "
                f"found {describe_io(self.session)}"
            )
        shape = ins[0].shape
        self.input_name = ins[0].name
        self.size_px = shape[2] if isinstance(shape[2], int) else 1024
        self.output_name = "image_embeddings"
        if self.output_name not in {o.name for o in self.session.get_outputs()}:
            raise ModelError(
                f"{self.path}: expected an output image_embeddings [1, 256, 64, 64], "
                f"found {describe_io(self.session)}"
            )

    def preprocess(self, image: NDArray[np.uint8]) -> NDArray[np.float32]:
        """(1, 3, S, S) input: RGB, longest side to S, SAM mean/std, zero padding."""
        img = image if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        H, W = img.shape[:2]
        s = self.size_px / max(H, W)
        nw, nh = round(W * s), round(H * s)
        x = cv2.resize(img, (nw, nh), interpolation=cv2.INTER_LINEAR)[..., ::-1]
        x = (x.astype(np.float32) - _PIXEL_MEAN) / _PIXEL_STD
        out = np.zeros((1, 3, self.size_px, self.size_px), dtype=np.float32)
        out[0, :, :nh, :nw] = x.transpose(2, 0, 1)
        return out

    def encode(self, image: NDArray[np.uint8], stamp_s: float) -> Embedding:
        """The embedding of ``image`` (taken at ``stamp_s``)."""
        try:
            emb = self.session.run([self.output_name], {self.input_name: self.preprocess(image)})
        except Exception as exc:  # onnxruntime's own exception types
            raise ModelError(f"{self.path}: encoder inference failed: {exc}") from None
        value = np.asarray(emb[0], dtype=np.float32)
        if value.ndim != 4 or value.shape[:2] != (1, 256):
            raise ModelError(
                f"{self.path}: image_embeddings: expected [1, 256, 64, 64], "
                f"found {list(value.shape)}"
            )
        H, W = image.shape[:2]
        return Embedding(value, stamp_s, (int(H), int(W)), _small(image))


class SamDecoder:
    """The box-prompted mask decoder: ``masks(embedding, dets) -> per-box masks``."""

    def __init__(
        self, path: str | Path, encoder_size_px: int, threads: int = 2, threshold: float = 0.0
    ) -> None:
        self.path = str(path)
        self.session = open_session(self.path, threads)
        names = {i.name for i in self.session.get_inputs()}
        outs = {o.name for o in self.session.get_outputs()}
        if names != _DECODER_INPUTS or not {"masks", "iou_predictions"} <= outs:
            raise ModelError(
                f"{self.path}: expected decoder inputs {', '.join(sorted(_DECODER_INPUTS))} "
                f"and outputs masks, iou_predictions; found {describe_io(self.session)}"
            )
        self.size_px = encoder_size_px
        self.threshold = threshold
        self._mask_input = np.zeros((1, 1, 256, 256), dtype=np.float32)

    def masks(self, emb: Embedding, dets: Detections) -> tuple[NDArray[np.bool_], ...]:
        """Each box's best mask (highest predicted IoU), cropped to ``box_int_px``."""
        H, W = emb.image_hw
        s = self.size_px / max(H, W)
        out: list[NDArray[np.bool_]] = []
        orig = np.array([H, W], dtype=np.float32)
        labels = np.array([[2.0, 3.0]], dtype=np.float32)
        for b, bi in zip(dets.xyxy_px, dets.box_int_px, strict=True):
            # Pixel-centre boxes (edges at -0.5) -> SAM's continuous coordinates, then scaled.
            pts = (np.array([[b[0], b[1]], [b[2], b[3]]]) + 0.5) * s
            feeds = {
                "image_embeddings": emb.value,
                "point_coords": pts[None].astype(np.float32),
                "point_labels": labels,
                "mask_input": self._mask_input,
                "has_mask_input": np.zeros(1, dtype=np.float32),
                "orig_im_size": orig,
            }
            try:
                m, iou = self.session.run(["masks", "iou_predictions"], feeds)
            except Exception as exc:  # onnxruntime's own exception types
                raise ModelError(f"{self.path}: decoder inference failed: {exc}") from None
            if m.ndim != 4 or m.shape[2:] != (H, W):
                raise ModelError(
                    f"{self.path}: masks: expected [1, M, {H}, {W}], found {list(m.shape)}"
                )
            best = int(np.argmax(np.asarray(iou).reshape(-1)))
            x1, y1, x2, y2 = (int(v) for v in bi)
            crop = np.zeros((max(y2 - y1, 0), max(x2 - x1, 0)), dtype=bool)
            cx1, cy1, cx2, cy2 = max(x1, 0), max(y1, 0), min(x2, W), min(y2, H)
            if cx2 > cx1 and cy2 > cy1:
                crop[cy1 - y1 : cy2 - y1, cx1 - x1 : cx2 - x1] = (
                    m[0, best, cy1:cy2, cx1:cx2] > self.threshold
                )
            out.append(crop)
        return tuple(out)


@dataclass(frozen=True, slots=True)
class SegmentResult:
    """Masks for one frame and where they came from.

    Attributes:
        masks: per detection, a mask cropped to its ``box_int_px``.
        source: ``sam`` (some boxes decoded from an embedding) or ``fallback`` (none).
        embedding_age_s: age of the embedding used, s (NaN for fallback).
        decoded: (n,) which boxes were decoded by the SAM-class model.
    """

    masks: tuple[NDArray[np.bool_], ...]
    source: Literal["sam", "fallback"]
    embedding_age_s: float
    decoded: NDArray[np.bool_]


class SamSegmenter:
    """Schedules the encoder and decodes every frame's boxes: ``segment(image, dets, now_s)``.

    Args:
        encode: image, stamp -> Embedding (``SamEncoder.encode``; tests pass their own).
        decode: embedding, detections -> masks (``SamDecoder.masks``).
        cfg: scheduling and validity settings.
    """

    def __init__(
        self,
        encode: Callable[[NDArray[np.uint8], float], Embedding],
        decode: Callable[[Embedding, Detections], tuple[NDArray[np.bool_], ...]],
        cfg: SamConfig | None = None,
    ) -> None:
        self.cfg = cfg or SamConfig()
        self._encode = encode
        self._decode = decode
        self._lock = threading.Condition()
        self._pending: tuple[NDArray[np.uint8], float] | None = None
        self._latest: Embedding | None = None
        self._busy = False
        self._closed = False
        self._error: BaseException | None = None
        self._frames = 0
        self.encodes = 0
        self.sam_frames = 0
        self.fallback_frames = 0
        self._thread: threading.Thread | None = None
        if self.cfg.schedule == "async":
            self._thread = threading.Thread(target=self._worker, name="sam-encoder", daemon=True)
            self._thread.start()

    @staticmethod
    def from_config(cfg: SamConfig) -> SamSegmenter:
        """Open the encoder and decoder files ``cfg`` names."""
        if not cfg.encoder_path or not cfg.decoder_path:
            raise ValueError(
                "encoder_path/decoder_path: expected two ONNX files, found "
                f"{cfg.encoder_path!r} and {cfg.decoder_path!r}"
            )
        enc = SamEncoder(cfg.encoder_path, cfg.threads)
        dec = SamDecoder(cfg.decoder_path, enc.size_px, cfg.threads, cfg.mask_threshold)
        return SamSegmenter(enc.encode, dec.masks, cfg)

    def _worker(self) -> None:
        while True:
            with self._lock:
                while self._pending is None and not self._closed:
                    self._lock.wait()
                if self._closed:
                    return
                assert self._pending is not None  # narrowed by the loop above
                image, stamp = self._pending
                self._pending = None
                self._busy = True
            try:
                emb = self._encode(image, stamp)
            except BaseException as exc:  # surfaced to the caller on its next segment()
                with self._lock:
                    self._error = exc
                    self._busy = False
                    self._lock.notify_all()
                return
            with self._lock:
                self._latest = emb
                self.encodes += 1
                self._busy = False
                self._lock.notify_all()

    def valid(
        self,
        emb: Embedding | None,
        small: NDArray[np.float32],
        image_hw: tuple[int, ...],
        now_s: float,
    ) -> bool:
        """Whether ``emb`` may be reused at ``now_s`` for an image (age and whole-image change)."""
        if emb is None or emb.image_hw != tuple(image_hw) or emb.small.shape != small.shape:
            return False
        if now_s - emb.stamp_s > self.cfg.max_embedding_age_s or now_s < emb.stamp_s - 1e-9:
            return False
        return float(np.mean(np.abs(small - emb.small))) <= self.cfg.max_image_change

    def boxes_to_decode(
        self, emb: Embedding, small: NDArray[np.float32], dets: Detections
    ) -> NDArray[np.bool_]:
        """(n,) boxes whose region is unchanged since the embedding, the largest first, capped."""
        h, w = small.shape
        unchanged = np.zeros(len(dets), dtype=bool)
        for i, (x1, y1, x2, y2) in enumerate(dets.xyxy_px):
            a0 = int(np.clip(np.floor((x1 + 0.5) * _SMALL_SCALE), 0, w - 1))
            b0 = int(np.clip(np.floor((y1 + 0.5) * _SMALL_SCALE), 0, h - 1))
            a1 = int(np.clip(np.ceil((x2 + 0.5) * _SMALL_SCALE), a0 + 1, w))
            b1 = int(np.clip(np.ceil((y2 + 0.5) * _SMALL_SCALE), b0 + 1, h))
            d = np.abs(small[b0:b1, a0:a1] - emb.small[b0:b1, a0:a1])
            unchanged[i] = float(d.mean()) <= self.cfg.max_box_change
        area = (dets.xyxy_px[:, 2] - dets.xyxy_px[:, 0]) * (dets.xyxy_px[:, 3] - dets.xyxy_px[:, 1])
        order = np.flatnonzero(unchanged)[np.argsort(-area[unchanged], kind="stable")]
        out = np.zeros(len(dets), dtype=bool)
        out[order[: self.cfg.max_decoded_boxes]] = True
        return out

    def _classical(
        self, image: NDArray[np.uint8], dets: Detections
    ) -> tuple[NDArray[np.bool_], ...]:
        if self.cfg.fallback == "classical":
            return segment_detections(image, dets)
        return tuple(
            np.zeros((int(b[3] - b[1]), int(b[2] - b[0])), dtype=bool) for b in dets.box_int_px
        )

    def segment(self, image: NDArray[np.uint8], dets: Detections, now_s: float) -> SegmentResult:
        """This frame's masks; hands the frame to the encoder as the schedule says."""
        self._frames += 1
        if self.cfg.schedule == "async":
            with self._lock:
                if self._error is not None:
                    raise self._error
                self._pending = (image, now_s)  # newest wins; an older pending frame is dropped
                self._lock.notify_all()
                emb = self._latest
        else:
            if (self._frames - 1) % self.cfg.every_n_frames == 0:
                self._latest = self._encode(image, now_s)
                self.encodes += 1
            emb = self._latest
        n = len(dets)
        decoded = np.zeros(n, dtype=bool)
        if n and emb is not None:
            small = _small(image)
            if self.valid(emb, small, image.shape[:2], now_s):
                decoded = self.boxes_to_decode(emb, small, dets)
        if not decoded.any():
            self.fallback_frames += 1
            return SegmentResult(self._classical(image, dets), "fallback", float("nan"), decoded)
        assert emb is not None  # decoded is all False without an embedding
        self.sam_frames += 1
        idx = np.flatnonzero(decoded)
        sam_masks = self._decode(emb, dets.select(idx))
        rest = np.flatnonzero(~decoded)
        other = self._classical(image, dets.select(rest)) if len(rest) else ()
        masks: list[NDArray[np.bool_]] = [np.zeros((0, 0), dtype=bool)] * n
        for k, m in zip(idx, sam_masks, strict=True):
            masks[k] = m
        for k, m in zip(rest, other, strict=True):
            masks[k] = m
        return SegmentResult(tuple(masks), "sam", now_s - emb.stamp_s, decoded)

    def wait_idle(self, timeout_s: float) -> bool:
        """Block until the encoder has no pending or running frame (tests, end of a recording)."""
        with self._lock:
            return self._lock.wait_for(
                lambda: (self._pending is None and not self._busy) or self._error is not None,
                timeout=timeout_s,
            )

    def close(self) -> None:
        """Stop the encoder thread."""
        with self._lock:
            self._closed = True
            self._lock.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
