"""Small ONNX graphs, built by the tests, in the layouts of the models users supply.

- ``depth_model``: ``[1, 3, H, W] -> [1, H, W]``, a known affine function of the pixel position
  (plus zero times the image mean, so the graph consumes its input).
- ``sam_encoder`` / ``sam_decoder``: the segment_anything ONNX export's names and shapes; the
  decoder returns, for a box prompt (labels 2 and 3), the logits ``1 - ((x - cx)/a)^2 -
  ((y - cy)/b)^2`` of the ellipse inscribed in the box, at the original image size; if the
  labels are not ``2, 3`` the mask is empty.
- ``matcher_batched`` / ``matcher_pair``: the LightGlue-ONNX and SuperGlue-style layouts; the
  right keypoints are the left grid moved by a fixed shift, plus planted bad matches.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

_OPSET = [helper.make_opsetid("", 17)]


def _const(name: str, value: np.ndarray) -> onnx.NodeProto:
    return helper.make_node("Constant", [], [name], value=numpy_helper.from_array(value, name))


def _save(graph: onnx.GraphProto, path: Path) -> Path:
    model = helper.make_model(graph, opset_imports=_OPSET)
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def depth_model(path: Path, h: int, w: int, a: float, bx: float, by: float) -> Path:
    """Output ``a + bx * (x + 0.5) / w + by * (y + 0.5) / h`` at output pixel (x, y)."""
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    grid = (a + bx * (xs + 0.5) / w + by * (ys + 0.5) / h).astype(np.float32)[None]
    nodes = [
        _const("grid", grid),
        _const("zero", np.array(0.0, np.float32)),
        helper.make_node("ReduceMean", ["image"], ["m"], keepdims=0),
        helper.make_node("Mul", ["m", "zero"], ["m0"]),
        helper.make_node("Add", ["grid", "m0"], ["depth"]),
    ]
    g = helper.make_graph(
        nodes,
        "depth",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, h, w])],
        [helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, h, w])],
    )
    return _save(g, path)


def sam_encoder(path: Path, size_px: int, input_name: str = "images") -> Path:
    """``[1, 3, S, S] -> image_embeddings [1, 256, 64, 64]`` (average pool + 1x1 conv)."""
    k = size_px // 64
    rng = np.random.default_rng(0)
    wconv = rng.normal(0, 0.1, (256, 3, 1, 1)).astype(np.float32)
    nodes = [
        _const("w", wconv),
        helper.make_node("AveragePool", [input_name], ["p"], kernel_shape=[k, k], strides=[k, k]),
        helper.make_node("Conv", ["p", "w"], ["image_embeddings"]),
    ]
    g = helper.make_graph(
        nodes,
        "sam_encoder",
        [helper.make_tensor_value_info(input_name, TensorProto.FLOAT, [1, 3, size_px, size_px])],
        [helper.make_tensor_value_info("image_embeddings", TensorProto.FLOAT, [1, 256, 64, 64])],
    )
    return _save(g, path)


def sam_decoder(path: Path, size_px: int, h: int, w: int) -> Path:
    """Box prompt -> ellipse logits at the original size ``h x w`` (fixed for the test)."""
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    X = (xs + 0.5)[None, None]  # continuous pixel centres
    Y = (ys + 0.5)[None, None]
    nodes = [
        _const("X", X),
        _const("Y", Y),
        _const("S", np.array(float(size_px), np.float32)),
        _const("half", np.array(0.5, np.float32)),
        _const("one", np.array(1.0, np.float32)),
        _const("five", np.array(5.0, np.float32)),
        _const("eps", np.array(1e-6, np.float32)),
        _const("i0", np.array([0], np.int64)),
        _const("i1", np.array([1], np.int64)),
        _const("i2", np.array([2], np.int64)),
        _const("ax1", np.array([1], np.int64)),
        _const("ax2", np.array([2], np.int64)),
        # scale back from the S frame: coords * max(H, W) / S
        helper.make_node("ReduceMax", ["orig_im_size"], ["long"], keepdims=0),
        helper.make_node("Div", ["long", "S"], ["scale"]),
        helper.make_node("Mul", ["point_coords", "scale"], ["pc"]),
        helper.make_node("Slice", ["pc", "i0", "i1", "ax1"], ["p0"]),  # [1,1,2]
        helper.make_node("Slice", ["pc", "i1", "i2", "ax1"], ["p1"]),
        helper.make_node("Slice", ["p0", "i0", "i1", "ax2"], ["x1"]),  # [1,1,1]
        helper.make_node("Slice", ["p0", "i1", "i2", "ax2"], ["y1"]),
        helper.make_node("Slice", ["p1", "i0", "i1", "ax2"], ["x2"]),
        helper.make_node("Slice", ["p1", "i1", "i2", "ax2"], ["y2"]),
        helper.make_node("Add", ["x1", "x2"], ["sx"]),
        helper.make_node("Mul", ["sx", "half"], ["cx"]),
        helper.make_node("Add", ["y1", "y2"], ["sy"]),
        helper.make_node("Mul", ["sy", "half"], ["cy"]),
        helper.make_node("Sub", ["x2", "x1"], ["dx"]),
        helper.make_node("Mul", ["dx", "half"], ["a0"]),
        helper.make_node("Add", ["a0", "eps"], ["a"]),
        helper.make_node("Sub", ["y2", "y1"], ["dy"]),
        helper.make_node("Mul", ["dy", "half"], ["b0"]),
        helper.make_node("Add", ["b0", "eps"], ["b"]),
        helper.make_node("Unsqueeze", ["cx", "i0"], ["cx4"]),
        helper.make_node("Unsqueeze", ["cy", "i0"], ["cy4"]),
        helper.make_node("Unsqueeze", ["a", "i0"], ["a4"]),
        helper.make_node("Unsqueeze", ["b", "i0"], ["b4"]),
        helper.make_node("Sub", ["X", "cx4"], ["ux"]),
        helper.make_node("Div", ["ux", "a4"], ["nx"]),
        helper.make_node("Mul", ["nx", "nx"], ["nx2"]),
        helper.make_node("Sub", ["Y", "cy4"], ["uy"]),
        helper.make_node("Div", ["uy", "b4"], ["ny"]),
        helper.make_node("Mul", ["ny", "ny"], ["ny2"]),
        helper.make_node("Add", ["nx2", "ny2"], ["r2"]),
        helper.make_node("Sub", ["one", "r2"], ["ell"]),
        # labels must be 2 and 3 (a box): otherwise every logit is pushed below zero
        helper.make_node("ReduceSum", ["point_labels"], ["lsum"], keepdims=0),
        helper.make_node("Equal", ["lsum", "five"], ["isbox"]),
        helper.make_node("Cast", ["isbox"], ["isboxf"], to=TensorProto.FLOAT),
        helper.make_node("Sub", ["isboxf", "one"], ["pen0"]),
        helper.make_node("Mul", ["pen0", "five"], ["pen"]),
        helper.make_node("ReduceMean", ["image_embeddings"], ["em"], keepdims=0),
        helper.make_node("Mul", ["em", "eps"], ["emt"]),
        helper.make_node("Add", ["ell", "pen"], ["m1"]),
        helper.make_node("Add", ["m1", "emt"], ["masks"]),
        _const("iou", np.array([[0.9]], np.float32)),
        helper.make_node("Identity", ["iou"], ["iou_predictions"]),
        helper.make_node("Mul", ["mask_input", "has_mask_input"], ["low_res_masks"]),
    ]
    g = helper.make_graph(
        nodes,
        "sam_decoder",
        [
            helper.make_tensor_value_info("image_embeddings", TensorProto.FLOAT, [1, 256, 64, 64]),
            helper.make_tensor_value_info("point_coords", TensorProto.FLOAT, [1, 2, 2]),
            helper.make_tensor_value_info("point_labels", TensorProto.FLOAT, [1, 2]),
            helper.make_tensor_value_info("mask_input", TensorProto.FLOAT, [1, 1, 256, 256]),
            helper.make_tensor_value_info("has_mask_input", TensorProto.FLOAT, [1]),
            helper.make_tensor_value_info("orig_im_size", TensorProto.FLOAT, [2]),
        ],
        [
            helper.make_tensor_value_info("masks", TensorProto.FLOAT, [1, 1, h, w]),
            helper.make_tensor_value_info("iou_predictions", TensorProto.FLOAT, [1, 1]),
            helper.make_tensor_value_info("low_res_masks", TensorProto.FLOAT, [1, 1, 256, 256]),
        ],
    )
    return _save(g, path)


def matcher_keypoints(
    grid_xy: np.ndarray, shift_xy: tuple[float, float], bad: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Left keypoints, right keypoints (left + shift, then the planted bad ones), scores."""
    k0 = np.asarray(grid_xy, np.float32)
    k1 = k0 + np.asarray(shift_xy, np.float32)
    k1[: len(bad)] += np.asarray(bad, np.float32)
    scores = np.full(len(k0), 0.9, np.float32)
    return k0, k1, scores


def matcher_batched(path: Path, k0: np.ndarray, k1: np.ndarray, scores: np.ndarray) -> Path:
    """``images [2, 1, H, W] -> keypoints [2, K, 2], matches [K, 3], mscores [K]``."""
    K = len(k0)
    matches = np.column_stack([np.zeros(K), np.arange(K), np.arange(K)]).astype(np.int64)
    nodes = [
        _const("kp", np.stack([k0, k1])),
        _const("mt", matches),
        _const("sc", scores),
        _const("zero", np.array(0.0, np.float32)),
        helper.make_node("ReduceMean", ["images"], ["m"], keepdims=0),
        helper.make_node("Mul", ["m", "zero"], ["m0"]),
        helper.make_node("Add", ["kp", "m0"], ["keypoints"]),
        helper.make_node("Identity", ["mt"], ["matches"]),
        helper.make_node("Add", ["sc", "m0"], ["mscores"]),
    ]
    g = helper.make_graph(
        nodes,
        "matcher",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [2, 1, "H", "W"])],
        [
            helper.make_tensor_value_info("keypoints", TensorProto.FLOAT, [2, K, 2]),
            helper.make_tensor_value_info("matches", TensorProto.INT64, [K, 3]),
            helper.make_tensor_value_info("mscores", TensorProto.FLOAT, [K]),
        ],
    )
    return _save(g, path)


def matcher_pair(path: Path, k0: np.ndarray, k1: np.ndarray, scores: np.ndarray) -> Path:
    """``image0, image1 -> keypoints0, keypoints1, matches0, matching_scores0``."""
    K = len(k0)
    nodes = [
        _const("k0", k0[None]),
        _const("k1", k1[None]),
        _const("m0", np.arange(K, dtype=np.int64)[None]),
        _const("sc", scores[None]),
        _const("zero", np.array(0.0, np.float32)),
        helper.make_node("ReduceMean", ["image0"], ["a"], keepdims=0),
        helper.make_node("ReduceMean", ["image1"], ["b"], keepdims=0),
        helper.make_node("Add", ["a", "b"], ["ab"]),
        helper.make_node("Mul", ["ab", "zero"], ["z"]),
        helper.make_node("Add", ["k0", "z"], ["keypoints0"]),
        helper.make_node("Add", ["k1", "z"], ["keypoints1"]),
        helper.make_node("Identity", ["m0"], ["matches0"]),
        helper.make_node("Add", ["sc", "z"], ["matching_scores0"]),
    ]
    g = helper.make_graph(
        nodes,
        "matcher_pair",
        [
            helper.make_tensor_value_info("image0", TensorProto.FLOAT, [1, 1, "H0", "W0"]),
            helper.make_tensor_value_info("image1", TensorProto.FLOAT, [1, 1, "H1", "W1"]),
        ],
        [
            helper.make_tensor_value_info("keypoints0", TensorProto.FLOAT, [1, K, 2]),
            helper.make_tensor_value_info("keypoints1", TensorProto.FLOAT, [1, K, 2]),
            helper.make_tensor_value_info("matches0", TensorProto.INT64, [1, K]),
            helper.make_tensor_value_info("matching_scores0", TensorProto.FLOAT, [1, K]),
        ],
    )
    return _save(g, path)
