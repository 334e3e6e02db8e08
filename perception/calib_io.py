"""Reading and writing stereo calibrations in the three supported file formats.

- OpenCV stereo calibration as written by OpenCV's ``stereo_calib`` sample: ``intrinsics.yml``
  (``M1 D1 M2 D2``) and ``extrinsics.yml`` (``R T``, optionally ``R1 R2 P1 P2 Q``), or one file
  holding all of them. The sample writes no image size and no unit: the size is read from
  ``image_width``/``image_height`` or ``imageSize`` when present, else must be passed. The unit
  of ``T`` (the checkerboard's square-size unit) is declared, or inferred where only one of m
  and mm gives a baseline an ROV stereo rig can have (``ROV_BASELINE_RANGE_M``); the inference
  is stated in the calibration's ``source``, and an undecidable ``T`` is refused.
- A pair of ROS ``camera_info`` YAML files (``camera_calibration``'s output): left and right,
  with the baseline in the right projection matrix (``P[0,3] = -fx b``), metres by ROS convention.
- The project's own YAML (``fishaware_stereo_calibration: 1``), which states its unit.

Every loader returns a validated ``StereoCalibration`` or raises ``CalibrationError`` naming
the file and the field.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from perception.calibration import UNIT_SCALE_M, CalibrationError, StereoCalibration

PROJECT_KEY = "fishaware_stereo_calibration"

# Baselines an ROV stereo rig can have, m: from a compact housing (~1 cm) to a wide frame-mounted
# pair (1 m). Used only to infer an undeclared unit of T, never to reject a declared one.
ROV_BASELINE_RANGE_M = (0.01, 1.0)


def _unit_scale(source: str, unit: str | None) -> float:
    if unit not in UNIT_SCALE_M:
        raise CalibrationError(
            source,
            "translation unit",
            "a declared unit of T, 'm' or 'mm' (e.g. --translation-unit mm)",
            unit if unit is not None else "none",
        )
    return UNIT_SCALE_M[unit]


def infer_translation_unit(source: str, T: Any) -> tuple[str, str]:
    """The unit of an undeclared OpenCV ``T``, and a sentence saying how it was inferred.

    A unit is inferred only when exactly one of m and mm puts ``|T|`` inside
    ``ROV_BASELINE_RANGE_M`` (|T| = 0.0652 can only be 65.2 mm: 0.0652 mm is no stereo rig);
    otherwise the unit must be declared.

    Raises:
        CalibrationError: naming ``source`` when neither or both units are plausible.
    """
    try:
        t = float(np.linalg.norm(np.asarray(T, dtype=np.float64)))
    except (TypeError, ValueError):
        raise CalibrationError(source, "T", "a numeric 3-vector", T) from None
    lo, hi = ROV_BASELINE_RANGE_M
    fits = [u for u, scale in UNIT_SCALE_M.items() if lo <= t * scale <= hi]
    as_mm = {u: t * scale * 1e3 for u, scale in UNIT_SCALE_M.items()}
    if len(fits) != 1:
        raise CalibrationError(
            source,
            "translation unit",
            "a declared unit of T, 'm' or 'mm' (e.g. --translation-unit mm)",
            f"none, and |T| = {t:g} cannot be told apart ({as_mm['m']:g} mm if in m, "
            f"{as_mm['mm']:g} mm if in mm: {'both' if fits else 'neither'} in the "
            f"{lo * 1e3:g}-{hi * 1e3:g} mm of an ROV stereo rig)",
        )
    unit = fits[0]
    other = "mm" if unit == "m" else "m"
    note = (
        f"translation unit {unit} inferred: |T| = {t:g} is a {as_mm[unit]:g} mm baseline in "
        f"{unit} and {as_mm[other]:g} mm in {other}, and only {unit} is inside the "
        f"{lo * 1e3:g}-{hi * 1e3:g} mm of an ROV stereo rig; pass --translation-unit to override"
    )
    return unit, note


def _read_opencv(path: Path) -> dict[str, Any]:
    text = path.read_text(encoding="utf-8", errors="replace") if path.exists() else None
    if text is None:
        raise CalibrationError(str(path), "<file>", "a readable OpenCV YAML file", "no such file")
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_FORMAT_YAML)
    if not fs.isOpened():
        raise CalibrationError(str(path), "<file>", "an OpenCV FileStorage YAML file", "unreadable")
    out: dict[str, Any] = {}
    try:
        root = fs.root()
        for key in root.keys():  # noqa: SIM118 (a cv2.FileNode, not a dict)
            node = fs.getNode(key)
            if node.isMap() and node.mat() is not None:
                out[key] = node.mat()
            elif node.isSeq():
                out[key] = [node.at(i).real() for i in range(node.size())]
            elif node.isReal() or node.isInt():
                out[key] = node.real()
            else:
                m = node.mat()
                out[key] = m if m is not None else node.string()
    finally:
        fs.release()
    return out


def _image_size(
    source: str, data: dict[str, Any], image_size_px: tuple[int, int] | None
) -> tuple[int, int]:
    if "image_width" in data and "image_height" in data:
        return int(data["image_width"]), int(data["image_height"])
    for key in ("imageSize", "image_size"):
        if key in data:
            size = np.asarray(data[key]).reshape(-1)
            if size.size != 2:
                raise CalibrationError(source, key, "[width, height]", size.tolist())
            return int(size[0]), int(size[1])
    if image_size_px is not None:
        return image_size_px
    raise CalibrationError(
        source,
        "image size",
        "image_width/image_height or imageSize in the file, or an explicit size (--image-size WxH)",
        "none",
    )


def _need(source: str, data: dict[str, Any], key: str) -> Any:
    if key not in data or data[key] is None or (isinstance(data[key], str) and not data[key]):
        raise CalibrationError(source, key, "a matrix", "missing")
    return data[key]


def load_opencv(
    intrinsics: str | Path,
    extrinsics: str | Path | None,
    translation_unit: str | None,
    image_size_px: tuple[int, int] | None = None,
) -> StereoCalibration:
    """Load OpenCV ``stereo_calib`` output (``extrinsics`` None: one file with everything)."""
    ipath = Path(intrinsics)
    intr = _read_opencv(ipath)
    epath = Path(extrinsics) if extrinsics is not None else ipath
    extr = _read_opencv(epath) if extrinsics is not None else intr
    src_i, src_e = str(ipath), str(epath)
    note = ""
    if translation_unit is None:
        translation_unit, note = infer_translation_unit(src_e, _need(src_e, extr, "T"))
    scale = _unit_scale(src_e, translation_unit)
    size = _image_size(src_i, {**extr, **intr}, image_size_px)
    rect: dict[str, Any] = {}
    have = [k for k in ("R1", "R2", "P1", "P2", "Q") if k in extr]
    if have:
        for k in ("R1", "R2", "P1", "P2", "Q"):
            rect[k] = np.asarray(_need(src_e, extr, k), dtype=np.float64)
        rect["P2"] = rect["P2"].copy()
        rect["P2"][:, 3] *= scale
        rect["Q"] = rect["Q"].copy()
        rect["Q"][3, :] /= scale
    T = np.asarray(_need(src_e, extr, "T"), dtype=np.float64).reshape(-1) * scale
    files = {"K1": src_i, "K2": src_i, "D1": src_i, "D2": src_i, "*": src_e}
    return _build(
        files,
        size,
        K1=_need(src_i, intr, "M1"),
        D1=_need(src_i, intr, "D1"),
        K2=_need(src_i, intr, "M2"),
        D2=_need(src_i, intr, "D2"),
        R=_need(src_e, extr, "R"),
        T=T,
        source=(f"{src_i} + {src_e}" if extrinsics is not None else src_i)
        + (f" ({note})" if note else ""),
        **rect,
    )


def _build(
    field_files: dict[str, str],
    size: tuple[int, int],
    *,
    K1: Any,
    D1: Any,
    K2: Any,
    D2: Any,
    R: Any,
    T: Any,
    source: str,
    **rect: Any,
) -> StereoCalibration:
    """Construct and validate; an error names the one file its field came from."""
    try:
        return StereoCalibration(
            int(size[0]),
            int(size[1]),
            K1,
            D1,
            K2,
            D2,
            R,
            T,
            source,
            rect.get("R1"),
            rect.get("R2"),
            rect.get("P1"),
            rect.get("P2"),
            rect.get("Q"),
        )
    except CalibrationError as exc:
        where = field_files.get(exc.field_name, field_files.get("*", source))
        raise CalibrationError(where, exc.field_name, exc.expected, exc.found) from None


def _read_yaml(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise CalibrationError(str(path), "<file>", "a readable YAML file", exc.strerror) from None
    if text.lstrip().startswith("%YAML"):
        raise CalibrationError(str(path), "<file>", "plain YAML", "an OpenCV FileStorage file")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise CalibrationError(
            str(path), "<file>", "valid YAML", str(exc).splitlines()[0]
        ) from None
    if not isinstance(data, dict):
        raise CalibrationError(str(path), "<root>", "a mapping", type(data).__name__)
    return data


def _ros_matrix(source: str, data: dict[str, Any], key: str, shape: tuple[int, int]) -> Any:
    node = data.get(key)
    if not isinstance(node, dict) or "data" not in node:
        raise CalibrationError(source, key, "a mapping with rows, cols, data", "missing")
    arr = np.asarray(node["data"], dtype=np.float64)
    if arr.size != shape[0] * shape[1]:
        raise CalibrationError(source, f"{key}.data", f"{shape[0] * shape[1]} values", arr.size)
    return arr.reshape(shape)


def load_ros_pair(
    left: str | Path, right: str | Path, translation_unit: str = "m"
) -> StereoCalibration:
    """Load a left and a right ROS ``camera_info`` YAML (``camera_calibration`` stereo output)."""
    lp, rp = Path(left), Path(right)
    ld, rd = _read_yaml(lp), _read_yaml(rp)
    scale = _unit_scale(str(rp), translation_unit)
    sizes = []
    for p, d in ((lp, ld), (rp, rd)):
        if "image_width" not in d or "image_height" not in d:
            raise CalibrationError(str(p), "image_width/image_height", "the image size", "missing")
        sizes.append((int(d["image_width"]), int(d["image_height"])))
    if sizes[0] != sizes[1]:
        raise CalibrationError(str(rp), "image_width/image_height", f"{sizes[0]}", sizes[1])
    K1 = _ros_matrix(str(lp), ld, "camera_matrix", (3, 3))
    K2 = _ros_matrix(str(rp), rd, "camera_matrix", (3, 3))
    R1 = _ros_matrix(str(lp), ld, "rectification_matrix", (3, 3))
    R2 = _ros_matrix(str(rp), rd, "rectification_matrix", (3, 3))
    P1 = _ros_matrix(str(lp), ld, "projection_matrix", (3, 4))
    P2 = _ros_matrix(str(rp), rd, "projection_matrix", (3, 4)).copy()
    P2[:, 3] *= scale
    D1 = np.asarray((ld.get("distortion_coefficients") or {}).get("data", []), dtype=np.float64)
    D2 = np.asarray((rd.get("distortion_coefficients") or {}).get("data", []), dtype=np.float64)
    for p, d in ((lp, ld), (rp, rd)):
        model = d.get("distortion_model", "plumb_bob")
        if model not in ("plumb_bob", "rational_polynomial"):
            raise CalibrationError(
                str(p), "distortion_model", "plumb_bob or rational_polynomial", model
            )
    if P2[0, 0] <= 0:
        raise CalibrationError(str(rp), "projection_matrix", "a positive focal length", P2[0, 0])
    b = -P2[0, 3] / P2[0, 0]
    # Rectified frames are parallel and offset by b: p_r = R2^T (R1 p_l - [b, 0, 0]).
    if b == 0 and P1[0, 3] != 0:  # the baseline sits in the first file: the right camera's
        raise CalibrationError(
            str(rp),
            "projection_matrix",
            "P[0,3] = -fx b with b != 0 in the right camera's file",
            f"0.0, while {lp} has P[0,3] = {P1[0, 3]:g}: the files look swapped: pass the "
            "left camera first",
        )
    if b == 0:
        raise CalibrationError(str(rp), "projection_matrix", "P[0,3] = -fx b with b != 0", 0.0)
    R = R2.T @ R1
    T = -R2.T @ np.array([b, 0.0, 0.0])
    # OpenCV's Q for CALIB_ZERO_DISPARITY-style rectification (Tx = -b).
    Q = np.array(
        [
            [1.0, 0.0, 0.0, -P1[0, 2]],
            [0.0, 1.0, 0.0, -P1[1, 2]],
            [0.0, 0.0, 0.0, P1[0, 0]],
            [0.0, 0.0, 1.0 / b, -(P1[0, 2] - P2[0, 2]) / b],
        ]
    )
    left_fields = ("K1", "D1", "R1", "P1")
    files = {k: str(lp) for k in left_fields} | {"*": str(rp)}
    return _build(
        files,
        sizes[0],
        K1=K1,
        D1=D1,
        K2=K2,
        D2=D2,
        R=R,
        T=T,
        source=f"{lp} + {rp}",
        R1=R1,
        R2=R2,
        P1=P1,
        P2=P2,
        Q=Q,
    )


def load_project(path: str | Path) -> StereoCalibration:
    """Load the project's own calibration YAML (see ``save_project``)."""
    p = Path(path)
    d = _read_yaml(p)
    s = str(p)
    if d.get(PROJECT_KEY) != 1:
        raise CalibrationError(s, PROJECT_KEY, "1 (the format version)", d.get(PROJECT_KEY))
    scale = _unit_scale(s, d.get("translation_unit"))
    for cam in ("left", "right"):
        if not isinstance(d.get(cam), dict):
            raise CalibrationError(s, cam, "a mapping with K and D", "missing")
    for key in ("image_width_px", "image_height_px"):
        if key not in d:
            raise CalibrationError(s, key, "the image size in pixels", "missing")
    for key in ("R", "T"):
        if key not in d:
            raise CalibrationError(s, key, "a matrix", "missing")
    for cam in ("left", "right"):
        if "K" not in d[cam]:
            raise CalibrationError(s, f"{cam}.K", "a 3x3 matrix", "missing")
    size = (d["image_width_px"], d["image_height_px"])
    if not all(isinstance(v, int) for v in size):
        raise CalibrationError(s, "image_width_px/image_height_px", "integers", size)
    return _build(
        {"*": s},
        size,
        K1=d["left"]["K"],
        D1=d["left"].get("D", []),
        K2=d["right"]["K"],
        D2=d["right"].get("D", []),
        R=d["R"],
        T=np.asarray(d["T"], dtype=np.float64) * scale,
        source=s,
    )


def save_project(calib: StereoCalibration, path: str | Path) -> None:
    """Write ``calib`` in the project's YAML format (T in metres)."""
    data = {
        PROJECT_KEY: 1,
        "translation_unit": "m",
        "image_width_px": int(calib.image_width_px),
        "image_height_px": int(calib.image_height_px),
        "left": {"K": calib.K1.tolist(), "D": calib.D1.tolist()},
        "right": {"K": calib.K2.tolist(), "D": calib.D2.tolist()},
        "R": calib.R.tolist(),
        "T": calib.T_m.tolist(),
    }
    Path(path).write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")


def load_calibration(
    paths: list[str] | list[Path] | tuple[str | Path, ...],
    translation_unit: str | None = None,
    image_size_px: tuple[int, int] | None = None,
) -> StereoCalibration:
    """Load a calibration from one or two files, recognising the format from their contents.

    One file: the project YAML, or an OpenCV file with all of ``M1 D1 M2 D2 R T``. Two files:
    OpenCV ``intrinsics.yml`` + ``extrinsics.yml`` (either order), or ROS left + right
    ``camera_info``. ``translation_unit`` overrides the unit; OpenCV files without it get the
    unit ``infer_translation_unit`` can tell, or are refused.
    """
    ps = [Path(p) for p in paths]
    if not 1 <= len(ps) <= 2:
        raise CalibrationError(
            ", ".join(map(str, ps)) or "<none>", "files", "one or two calibration files", len(ps)
        )
    for p in ps:
        if not p.is_file():
            raise CalibrationError(str(p), "<file>", "an existing calibration file", "no such file")
    heads = [p.read_text(encoding="utf-8", errors="replace")[:4096] for p in ps]
    if all(h.lstrip().startswith("%YAML") for h in heads):
        if len(ps) == 1:
            return load_opencv(ps[0], None, translation_unit, image_size_px)
        first_is_intr = "M1" in heads[0]
        intr, extr = (ps[0], ps[1]) if first_is_intr else (ps[1], ps[0])
        return load_opencv(intr, extr, translation_unit, image_size_px)
    if len(ps) == 1:
        if PROJECT_KEY not in heads[0]:
            raise CalibrationError(
                str(ps[0]),
                PROJECT_KEY,
                "a fishaware calibration YAML (or pass two files: OpenCV or ROS pairs)",
                "missing",
            )
        if translation_unit is not None:
            raise CalibrationError(
                str(ps[0]), "translation_unit", "no override (the file declares it)", "one"
            )
        return load_project(ps[0])
    if all("camera_matrix" in h for h in heads):
        return load_ros_pair(ps[0], ps[1], translation_unit or "m")
    raise CalibrationError(
        " + ".join(map(str, ps)),
        "<format>",
        "OpenCV intrinsics/extrinsics YAML or a ROS camera_info pair",
        "neither",
    )
