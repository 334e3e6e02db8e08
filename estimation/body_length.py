"""Body length per fish: a population prior refined by the stereo size measurements.

Each track starts from the population prior (``TrackerConfig.body_length_prior_m``, from mean
weight and Fulton's condition factor, with ``body_length_prior_sigma_m``). A fish's length does
not change over a pass, so each size measurement is fused as a static scalar Kalman update
(inverse-variance weighting). Successive measurements of one fish share biases (fin pose, mask
edges), so the posterior standard deviation is floored rather than allowed to shrink as
``1/sqrt(n)`` forever.
"""

from __future__ import annotations

import numpy as np

from fishaware.frames import FloatArray
from fishaware.types import BoolArray


def fuse_body_length(
    mean_m: FloatArray,
    var_m2: FloatArray,
    measured_m: FloatArray,
    measured_sigma_m: FloatArray,
    default_sigma_m: float,
    sigma_floor_m: float,
    valid_range_m: tuple[float, float],
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Fuse one size measurement (or none) per track into its body-length estimate.

    Args:
        mean_m: (k,) current estimates, m.
        var_m2: (k,) their variances, m^2.
        measured_m: (k,) measured lengths, m; NaN where the perception had none.
        measured_sigma_m: (k,) their standard deviations, m; NaN or <= 0 -> ``default_sigma_m``.
        default_sigma_m: standard deviation of a measurement that comes without one, m.
        sigma_floor_m: smallest posterior standard deviation, m.
        valid_range_m: measurements outside ``[lo, hi]`` are ignored, m.

    Returns:
        ``(mean_m, var_m2, used)``: updated estimates and variances, and which measurements
        were used (bool (k,)).
    """
    lo, hi = valid_range_m
    used = np.isfinite(measured_m) & (measured_m >= lo) & (measured_m <= hi)
    sigma = np.where(
        np.isfinite(measured_sigma_m) & (measured_sigma_m > 0), measured_sigma_m, default_sigma_m
    )
    r = sigma * sigma
    gain = np.where(used, var_m2 / (var_m2 + r), 0.0)
    innovation = np.where(used, measured_m - mean_m, 0.0)
    mean_new: FloatArray = mean_m + gain * innovation
    var_new = np.maximum((1.0 - gain) * var_m2, sigma_floor_m * sigma_floor_m)
    var_out: FloatArray = np.where(used, var_new, var_m2)
    return mean_new, var_out, used
