"""Pairing left and right images by stamp, inside the perception node (no rclpy).

The paper's graph synchronised left and right *results* across nodes and fell to 1.15 Hz. Here
the perception node receives both images and pairs them itself: a left and a right image with
the same stamp (within ``tolerance_s``) make one ``StereoFrame``. Each side's images arrive in
stamp order, so an image whose partner side has already delivered a later stamp has lost its
partner and is released alone at once (a left image as a mono frame with ``right=None``, a
right image dropped); an image is also released when its own side has moved ``max_wait_s``
past it (the partner stream stopped). A lost right image never stalls the pipeline, a pair is
never mixed from two exposures, and a busy node whose executor delivers several left images
before the right ones (both queues filled during a long detection) still pairs them all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fishaware.config import spec
from fishaware.types import StereoFrame


@dataclass(frozen=True, slots=True)
class SyncConfig:
    """How the perception node pairs left and right images."""

    tolerance_s: float = spec(
        0.001, 0.0, 1.0, "left and right stamps this close are one exposure, s"
    )
    max_wait_s: float = spec(
        2.0, 0.0, 60.0, "an image is released alone once its own side is this far past it, s"
    )
    max_pending: int = spec(8, 1, 1000, "most unpaired images kept per side")
    process_unpaired_left: bool = spec(
        True, doc="a left image without its right is processed as a mono frame (right=None)"
    )


class StereoSync:
    """Pairs left and right images by stamp (see the module docstring).

    Attributes:
        paired, left_alone, right_dropped: counts of what happened to the images.
    """

    def __init__(self, cfg: SyncConfig | None = None) -> None:
        self.cfg = cfg if cfg is not None else SyncConfig()
        self._left: dict[float, NDArray[np.uint8]] = {}
        self._right: dict[float, NDArray[np.uint8]] = {}
        self.paired = 0
        self.left_alone = 0
        self.right_dropped = 0
        self._index = 0
        self._newest_left_s = -np.inf
        self._newest_right_s = -np.inf

    def _match(self, stamp_s: float, other: dict[float, NDArray[np.uint8]]) -> float | None:
        best = None
        for t in other:
            if abs(t - stamp_s) <= self.cfg.tolerance_s and (
                best is None or abs(t - stamp_s) < abs(best - stamp_s)
            ):
                best = t
        return best

    def _frame(
        self, stamp_s: float, left: NDArray[np.uint8], right: NDArray[np.uint8] | None
    ) -> StereoFrame:
        self._index += 1
        return StereoFrame(stamp_s, left, right, self._index - 1)

    def add_left(self, stamp_s: float, image: NDArray[np.uint8]) -> list[StereoFrame]:
        """Offer a left image; returns the frames now complete (oldest first)."""
        self._newest_left_s = max(self._newest_left_s, stamp_s)
        t = self._match(stamp_s, self._right)
        if t is not None:
            right = self._right.pop(t)
            self.paired += 1
            return [*self._expire(), self._frame(stamp_s, image, right)]
        self._left[stamp_s] = image
        return self._expire()

    def add_right(self, stamp_s: float, image: NDArray[np.uint8]) -> list[StereoFrame]:
        """Offer a right image; returns the frames now complete (oldest first)."""
        self._newest_right_s = max(self._newest_right_s, stamp_s)
        t = self._match(stamp_s, self._left)
        if t is not None:
            left = self._left.pop(t)
            self.paired += 1
            return [*self._expire(), self._frame(t, left, image)]
        self._right[stamp_s] = image
        return self._expire()

    def _expire(self) -> list[StereoFrame]:
        """Release the images whose partner can no longer come (see the module docstring)."""
        out: list[StereoFrame] = []
        tol, wait = self.cfg.tolerance_s, self.cfg.max_wait_s
        for t in sorted(self._left):
            if (
                t < self._newest_right_s - tol
                or t < self._newest_left_s - wait
                or len(self._left) > self.cfg.max_pending
            ):
                image = self._left.pop(t)
                self.left_alone += 1
                if self.cfg.process_unpaired_left:
                    out.append(self._frame(t, image, None))
        for t in sorted(self._right):
            if (
                t < self._newest_left_s - tol
                or t < self._newest_right_s - wait
                or len(self._right) > self.cfg.max_pending
            ):
                del self._right[t]
                self.right_dropped += 1
        return out
