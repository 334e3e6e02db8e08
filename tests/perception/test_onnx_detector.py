from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from fishaware.frames import Frame
from perception.onnx_detector import DetectorConfig, ModelError, OnnxDetector, letterbox


def _model(path: Path, outputs: list[np.ndarray], input_hw: tuple[int, int] = (320, 320)) -> Path:
    """An ONNX graph whose outputs are the given tensors (the input is accepted, unused)."""
    nodes, outs, inits = [], [], []
    for i, arr in enumerate(outputs):
        inits.append(numpy_helper.from_array(arr.astype(np.float32), f"c{i}"))
        nodes.append(helper.make_node("Identity", [f"c{i}"], [f"output{i}"]))
        outs.append(helper.make_tensor_value_info(f"output{i}", TensorProto.FLOAT, list(arr.shape)))
    inp = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, *input_hw])
    graph = helper.make_graph(nodes, "g", [inp], outs, initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.save(model, path)
    return path


def _pred(
    boxes_in: np.ndarray, scores: np.ndarray, n_anchor: int = 50, extra: np.ndarray | None = None
) -> np.ndarray:
    """[1, 4+nc(+nm), N] with the given xyxy input-pixel boxes in the first anchors."""
    nc = scores.shape[1]
    nm = 0 if extra is None else extra.shape[1]
    p = np.zeros((1, 4 + nc + nm, n_anchor), np.float32)
    p[0, 0:4, :] = np.array([[10], [10], [4], [4]])  # background anchors: tiny, zero score
    k = len(boxes_in)
    p[0, 0, :k] = (boxes_in[:, 0] + boxes_in[:, 2]) / 2
    p[0, 1, :k] = (boxes_in[:, 1] + boxes_in[:, 3]) / 2
    p[0, 2, :k] = boxes_in[:, 2] - boxes_in[:, 0]
    p[0, 3, :k] = boxes_in[:, 3] - boxes_in[:, 1]
    p[0, 4 : 4 + nc, :k] = scores.T
    if extra is not None:
        p[0, 4 + nc :, :k] = extra.T
    return p


IMG = np.zeros((480, 640, 3), np.uint8)  # letterboxed into 320x320: scale 0.5, pad y 40


def _to_input(b: np.ndarray) -> np.ndarray:
    return b * 0.5 + np.array([0, 40, 0, 40])


def test_letterbox_matches_ultralytics_geometry():
    out, lb = letterbox(IMG, 320, 320)
    assert out.shape == (320, 320, 3)
    assert (lb.scale, lb.pad_x_px, lb.pad_y_px) == (0.5, 0, 40)
    assert out[0, 0, 0] == 114 and out[100, 100, 0] == 0


def test_detect_head_one_class_boxes_scores_and_nms(tmp_path: Path):
    orig = np.array(
        [[100, 100, 200, 180], [104, 102, 204, 182], [400, 300, 460, 420], [10, 10, 30, 30]], float
    )
    scores = np.array([[0.9], [0.6], [0.8], [0.1]])  # 2nd overlaps the 1st; 4th below threshold
    det = OnnxDetector(_model(tmp_path / "d1.onnx", [_pred(_to_input(orig), scores)]))
    assert (det.num_classes, det.num_mask_coeffs, det.input_w) == (1, 0, 320)
    d = det.detect(IMG, 1.5, Frame.CAM_LEFT_OPTICAL)
    print(d.xyxy_px, d.confidence)
    assert len(d) == 2
    np.testing.assert_allclose(d.xyxy_px, orig[[0, 2]] - 0.5, atol=1e-3)
    np.testing.assert_allclose(d.confidence, [0.9, 0.8], atol=1e-6)
    assert d.masks is None and d.stamp_s == 1.5 and d.camera == Frame.CAM_LEFT_OPTICAL


def test_detect_head_several_classes_and_class_filter(tmp_path: Path):
    orig = np.array([[100, 100, 200, 180], [104, 102, 204, 182], [400, 300, 460, 420]], float)
    scores = np.array([[0.1, 0.9, 0.0], [0.0, 0.0, 0.7], [0.5, 0.2, 0.3]])
    path = _model(tmp_path / "d3.onnx", [_pred(_to_input(orig), scores)])
    d = OnnxDetector(path).detect(IMG, 0.0, Frame.CAM_LEFT_OPTICAL)
    # Overlapping boxes of different classes both survive class-aware NMS.
    order = np.argsort(-d.confidence)
    np.testing.assert_array_equal(d.class_id[order], [1, 2, 0])
    np.testing.assert_allclose(d.xyxy_px[order], orig - 0.5, atol=1e-3)
    only = OnnxDetector(path, DetectorConfig(classes=(2,))).detect(IMG, 0.0, Frame.CAM_LEFT_OPTICAL)
    assert only.class_id.tolist() == [2]


@pytest.mark.parametrize("nc", [1, 2])
def test_segment_head_masks_land_where_the_prototypes_put_them(tmp_path: Path, nc: int):
    orig = np.array([[96, 100, 200, 180], [400, 300, 460, 420]], float)
    scores = np.zeros((2, nc))
    scores[0, 0] = 0.9
    scores[1, nc - 1] = 0.8
    nm, ph, pw = 32, 80, 80  # input / 4
    protos = np.full((1, nm, ph, pw), -10.0, np.float32)
    # Channel 0: proto pixel (i, j) covers input [4j, 4j + 4) = orig [8j, 8j + 8) in x and
    # orig [8i - 80, 8i - 72) in y (pad 40). Cols 12..17 -> orig x 96..143; rows 22..31 ->
    # orig y 96..175: the left ~half of box 0.
    protos[0, 0, 22:32, 12:18] = 10.0
    protos[0, 1, :, :] = 10.0  # channel 1: everywhere
    coef = np.zeros((2, nm))
    coef[0, 0] = 1.0
    coef[1, 1] = 1.0
    det = OnnxDetector(
        _model(tmp_path / "s.onnx", [_pred(_to_input(orig), scores, extra=coef), protos])
    )
    assert (det.num_classes, det.num_mask_coeffs) == (nc, 32)
    d = det.detect(IMG, 0.0, Frame.CAM_LEFT_OPTICAL)
    assert d.masks is not None and len(d) == 2
    bi = d.box_int_px
    for m, b in zip(d.masks, bi, strict=True):
        assert m.shape == (b[3] - b[1], b[2] - b[0])
    m0 = d.masks[0]
    cols = np.nonzero(m0.any(axis=0))[0] + bi[0, 0]
    print(
        "mask 0 columns",
        cols.min(),
        cols.max(),
        "fill",
        m0.mean(),
        "mask 1 fill",
        d.masks[1].mean(),
    )
    assert abs(cols.min() - 96) <= 1 and abs(cols.max() - 143) <= 1
    assert 0.4 < m0.mean() < 0.6
    assert d.masks[1].mean() > 0.95
    assert d.class_id.tolist() == [0, nc - 1]


def test_wrong_layouts_name_the_model_and_the_shapes(tmp_path: Path):
    p = _model(tmp_path / "flat.onnx", [np.zeros((1, 84), np.float32)])
    with pytest.raises(
        ModelError, match=r"flat.onnx: expected outputs \[1, 4\+nc, N\].*found \[1, 84\]"
    ):
        OnnxDetector(p)
    p = _model(tmp_path / "narrow.onnx", [np.zeros((1, 4, 100), np.float32)])
    with pytest.raises(ModelError, match=r"narrow.onnx: .*found \[1, 4, 100\]"):
        OnnxDetector(p)
    p = _model(
        tmp_path / "seg.onnx",
        [np.zeros((1, 20, 100), np.float32), np.zeros((1, 32, 80, 80), np.float32)],
    )
    with pytest.raises(ModelError, match=r"seg.onnx: .*found \[1, 20, 100\], \[1, 32, 80, 80\]"):
        OnnxDetector(p)
    with pytest.raises(ModelError, match=r"missing\.onnx: expected an ONNX model file"):
        OnnxDetector(tmp_path / "missing.onnx")
