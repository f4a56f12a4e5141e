"""The numpy policy as an ONNX graph: obs [N, 9] -> velocity set-points [N, 3] (m/s).

Same computation as `NumpyPolicy.act`: normalise, MLP (swish = x * sigmoid(x) between layers),
tanh of the first 3 outputs, times action_max. Opset 17, float32.
"""
from __future__ import annotations

import os
import pathlib

import numpy as np

from morpholander_jax.files import atomic_write
from morpholander_jax.policy_numpy import NumpyPolicy

OPSET = 17


def build_model(policy: NumpyPolicy):
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    inits, nodes = [], []

    def const(name, value, dtype=np.float32):
        inits.append(numpy_helper.from_array(np.asarray(value, dtype), name))
        return name

    x = "obs"
    nodes.append(helper.make_node("Sub", [x, const("obs_mean", policy.mean)], ["centred"]))
    nodes.append(helper.make_node("Div", ["centred", const("obs_std", policy.std)], ["x0"]))
    x = "x0"
    last = len(policy.layers) - 1
    for i, (w, b) in enumerate(policy.layers):
        nodes.append(helper.make_node("MatMul", [x, const(f"w{i}", w)], [f"mm{i}"]))
        nodes.append(helper.make_node("Add", [f"mm{i}", const(f"b{i}", b)], [f"z{i}"]))
        x = f"z{i}"
        if i < last:
            act = policy.header["activation"]
            if act == "swish":
                nodes.append(helper.make_node("Sigmoid", [x], [f"sig{i}"]))
                nodes.append(helper.make_node("Mul", [x, f"sig{i}"], [f"h{i}"]))
            elif act == "tanh":
                nodes.append(helper.make_node("Tanh", [x], [f"h{i}"]))
            else:
                nodes.append(helper.make_node("Relu", [x], [f"h{i}"]))
            x = f"h{i}"
    n = policy.action_size
    slice_args = [const("start", [0], np.int64), const("end", [n], np.int64), const("axis", [1], np.int64)]
    nodes.append(helper.make_node("Slice", [x] + slice_args, ["loc"]))
    nodes.append(helper.make_node("Tanh", ["loc"], ["squashed"]))
    nodes.append(helper.make_node("Mul", ["squashed", const("action_max", policy.action_max)], ["action"]))
    graph = helper.make_graph(
        nodes, "morpholander_follower_policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", policy.obs_size])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", n])], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                              producer_name="morpholander_jax")
    model.ir_version = 8
    onnx.checker.check_model(model)
    return model


def write_model(model, path: str | os.PathLike) -> pathlib.Path:
    """Write a built model atomically."""
    path = pathlib.Path(path)
    with atomic_write(path) as f:
        f.write(model.SerializeToString())
    return path
