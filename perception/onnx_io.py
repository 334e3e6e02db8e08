"""Opening a user's ONNX model on onnxruntime, with errors that name the file and the shapes.

Shared by the routes that run user-supplied models (learned matcher, monocular depth, SAM-class
segmenter). ``ModelError`` is the detector's (``perception.onnx_detector``), so every model
problem a user can meet is one exception type.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from perception.onnx_detector import ModelError

__all__ = ["ModelError", "describe_io", "open_session"]


def open_session(path: str | Path, threads: int) -> Any:
    """An ``onnxruntime.InferenceSession`` on the CPU, or ``ModelError`` naming the file."""
    import onnxruntime as ort

    p = str(path)
    if not Path(p).is_file():
        raise ModelError(f"{p}: expected an ONNX model file, found no such file")
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.log_severity_level = 3
    try:
        return ort.InferenceSession(p, sess_options=opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own exception types
        raise ModelError(f"{p}: expected a loadable ONNX model, found {exc}") from None


def describe_io(session: Any) -> str:
    """``inputs name[shape], ...; outputs name[shape], ...`` for error messages."""
    ins = ", ".join(f"{i.name}{list(i.shape)}" for i in session.get_inputs())
    outs = ", ".join(f"{o.name}{list(o.shape)}" for o in session.get_outputs())
    return f"inputs {ins}; outputs {outs}"
