"""Writes the small, deliberately wrong ONNX models the Rust policy tests refuse or survive.

    training/.venv/bin/python training/make_test_models.py

Each is a single Gemm `obs @ W + b`, built with onnx.helper (no torch needed):
- wrong-input.onnx: input [batch, 40] instead of [batch, 50];
- wrong-output.onnx: output [batch, 3] instead of [batch, 2];
- nan-output.onnx: the right shapes, but its bias is NaN, so every action is NaN;
- still.onnx: the right shapes, weights and bias zero, so every action is zero: a policy that
  never moves, which the bridge's stall escape must still fly to its goal.
"""
import os

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "policy", "tests", "fixtures")


def gemm_model(n_in, n_out, bias_value, weight=0.01):
    w = numpy_helper.from_array(np.full((n_in, n_out), weight, dtype=np.float32), "W")
    b = numpy_helper.from_array(np.full((n_out,), bias_value, dtype=np.float32), "b")
    node = helper.make_node("Gemm", ["obs", "W", "b"], ["action"])
    graph = helper.make_graph(
        [node],
        "laei-test",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", n_in])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", n_out])],
        initializer=[w, b],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    return model


def main():
    os.makedirs(OUT, exist_ok=True)
    for name, (n_in, n_out, bias, weight) in {
        "wrong-input.onnx": (40, 2, 0.0, 0.01),
        "wrong-output.onnx": (50, 3, 0.0, 0.01),
        "nan-output.onnx": (50, 2, float("nan"), 0.01),
        "still.onnx": (50, 2, 0.0, 0.0),
    }.items():
        onnx.save(gemm_model(n_in, n_out, bias, weight), os.path.join(OUT, name))
        print("wrote", os.path.join(OUT, name))


if __name__ == "__main__":
    main()
