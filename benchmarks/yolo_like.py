"""A random-weight conv net of YOLOv8n size with the Ultralytics detect output layout.

Only its cost matters (for ``bench_perception.py``): ~3 M parameters and ~8.7 GFLOPs at 640 px,
5 strided stages (16-256 channels, SiLU), three heads (strides 8/16/32) concatenated into
``[1, 4 + nc, N]`` with N = 8400 at 640 px. Built with ``onnx.helper``; no torch needed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

STAGES = ((16, 0), (32, 3), (64, 4), (128, 4), (256, 3))  # (width, extra 3x3 convs)


class _Builder:
    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.nodes: list[onnx.NodeProto] = []
        self.inits: list[onnx.TensorProto] = []
        self.params = 0
        self.macs_640 = 0
        self.k = 0

    def conv(
        self, x: str, cin: int, cout: int, k: int, s: int, hw_out_640: int, act: bool = True
    ) -> str:
        self.k += 1
        w = self.rng.normal(0, np.sqrt(2.0 / (cin * k * k)), (cout, cin, k, k)).astype(np.float32)
        b = np.zeros(cout, np.float32)
        self.inits += [
            numpy_helper.from_array(w, f"w{self.k}"),
            numpy_helper.from_array(b, f"b{self.k}"),
        ]
        self.params += w.size + b.size
        self.macs_640 += cin * cout * k * k * hw_out_640 * hw_out_640
        y = f"c{self.k}"
        self.nodes.append(
            helper.make_node("Conv", [x, f"w{self.k}", f"b{self.k}"], [y], kernel_shape=[k, k],
                             strides=[s, s], pads=[k // 2] * 4)
        )  # fmt: skip
        if not act:
            return y
        self.nodes.append(helper.make_node("Sigmoid", [y], [y + "s"]))
        self.nodes.append(helper.make_node("Mul", [y, y + "s"], [y + "a"]))
        return y + "a"


def build(path: str | Path, input_px: int, num_classes: int = 1, seed: int = 0) -> dict[str, float]:
    """Write the model for a square ``input_px`` input; returns its size (params, GFLOPs at 640)."""
    b = _Builder(seed)
    x, cin, hw = "images", 3, 640
    feats = []
    for i, (width, extra) in enumerate(STAGES):
        hw //= 2
        x = b.conv(x, cin, width, 3, 2, hw)
        for _ in range(extra):
            x = b.conv(x, width, width, 3, 1, hw)
        cin = width
        if i >= 2:
            feats.append((x, width, hw))
    outs = []
    for j, (f, c, hw) in enumerate(feats):
        h = b.conv(f, c, 64, 3, 1, hw)
        h = b.conv(h, 64, 64, 3, 1, hw)
        o = b.conv(h, 64, 4 + num_classes, 1, 1, hw, act=False)
        shape = numpy_helper.from_array(np.array([1, 4 + num_classes, -1], np.int64), f"shape{j}")
        b.inits.append(shape)
        b.nodes.append(helper.make_node("Reshape", [o, f"shape{j}"], [f"r{j}"]))
        outs.append(f"r{j}")
    b.nodes.append(helper.make_node("Concat", outs, ["cat"], axis=2))
    b.nodes.append(helper.make_node("Sigmoid", ["cat"], ["output0"]))
    n_anchor = sum((input_px // s) ** 2 for s in (8, 16, 32))
    graph = helper.make_graph(
        b.nodes,
        "yolo_like",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, input_px, input_px])],
        [
            helper.make_tensor_value_info(
                "output0", TensorProto.FLOAT, [1, 4 + num_classes, n_anchor]
            )
        ],
        initializer=b.inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.save(model, str(path))
    return {"params_M": b.params / 1e6, "gflops_640": 2 * b.macs_640 / 1e9}


if __name__ == "__main__":
    print(build("/tmp/yolo_like.onnx", 640))
