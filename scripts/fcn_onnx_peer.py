"""Builds the velofcn FCN as an ONNX graph from a velofcn safetensors file, runs it on onnxruntime, compares it
with velofcn-fcn's output for the same input, and times both engines at 1 and 2 threads.

Called by scripts/bench-fcn-vs-onnxruntime; prints `ratio_1t=R1 ratio_2t=R2` (ours / onnxruntime) last.
"""
import argparse
import json
import re
import statistics
import struct
import subprocess
import time

import numpy as np
import onnx
import onnxruntime as ort
from onnx import TensorProto, helper, numpy_helper

H, W = 64, 512


def read_safetensors(path):
    with open(path, "rb") as f:
        data = f.read()
    (n,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8 : 8 + n])
    meta = header.pop("__metadata__")
    body = data[8 + n :]
    tensors = {}
    for name, info in header.items():
        assert info["dtype"] == "F32", name
        a, b = info["data_offsets"]
        tensors[name] = np.frombuffer(body[a:b], dtype="<f4").reshape(info["shape"]).copy()
    return json.loads(meta["config"]), tensors


def build_model(cfg, t):
    nodes, inits = [], []

    def const(name, arr):
        inits.append(numpy_helper.from_array(np.asarray(arr, dtype=np.float32), name))
        return name

    def layer(op, name, inp, relu):
        spec = cfg[name]
        (kh, kw), (sh, sw), (ph, pw) = spec["kernel"], spec["stride"], spec["padding"]
        w = const(name + ".weight", t[name + ".weight"])
        b = const(name + ".bias", t[name + ".bias"])
        out = name + ("_pre" if relu else "")
        nodes.append(
            helper.make_node(
                op, [inp, w, b], [out], name=name, kernel_shape=[kh, kw], strides=[sh, sw], pads=[ph, pw, ph, pw]
            )
        )
        if relu:
            nodes.append(helper.make_node("Relu", [out], [name]))
        return name

    scale = const("input_scale", np.array(cfg["input_scale"], dtype=np.float32).reshape(1, 2, 1, 1))
    nodes.append(helper.make_node("Mul", ["input", scale], ["scaled"]))
    c1 = layer("Conv", "conv1", "scaled", True)
    c2 = layer("Conv", "conv2", c1, True)
    c3 = layer("Conv", "conv3", c2, True)
    d4 = layer("ConvTranspose", "deconv4", c3, True)
    nodes.append(helper.make_node("Concat", [c2, d4], ["cat5"], axis=1))
    d5a = layer("ConvTranspose", "deconv5a", "cat5", True)
    d5b = layer("ConvTranspose", "deconv5b", "cat5", True)
    nodes.append(helper.make_node("Concat", [c1, d5a], ["cat6a"], axis=1))
    nodes.append(helper.make_node("Concat", [c1, d5b], ["cat6b"], axis=1))
    logits = layer("ConvTranspose", "deconv6a", "cat6a", False)
    nodes.append(helper.make_node("Softmax", [logits], ["objectness"], axis=1))
    boxes = layer("ConvTranspose", "deconv6b", "cat6b", False)
    cb = cfg["deconv6b"]["out_channels"]
    if cb == 26:
        # The front/rear head: channels 24-25 go through a softmax, as velofcn's inference does.
        inits.append(numpy_helper.from_array(np.array([24, 2], dtype=np.int64), "split_sizes"))
        nodes.append(helper.make_node("Split", [boxes, "split_sizes"], ["box24", "head"], axis=1))
        nodes.append(helper.make_node("Softmax", ["head"], ["head_p"], axis=1))
        nodes.append(helper.make_node("Concat", ["box24", "head_p"], ["boxes"], axis=1))
    else:
        nodes.append(helper.make_node("Identity", [boxes], ["boxes"]))
    graph = helper.make_graph(
        nodes,
        "velofcn",
        [helper.make_tensor_value_info("input", TensorProto.FLOAT, [1, 2, H, W])],
        [
            helper.make_tensor_value_info("objectness", TensorProto.FLOAT, [1, 2, H, W]),
            helper.make_tensor_value_info("boxes", TensorProto.FLOAT, [1, cb, H, W]),
        ],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    return model


def session(model_bytes, threads):
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(model_bytes, so, providers=["CPUExecutionProvider"])


def time_ort(sess, x, iters):
    feed = {"input": x}
    for _ in range(5):
        sess.run(None, feed)
    times = []
    for _ in range(iters):
        t0 = time.perf_counter()
        sess.run(None, feed)
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3


def time_ours(args, threads, iters):
    out = subprocess.run(
        [args.bin, "forward", "--weights", args.weights, "--threads", str(threads), "--iters", str(iters)],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return float(re.search(r"median_ms=([0-9.]+)", out).group(1))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--weights", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--iters", type=int, default=50)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()

    cfg, tensors = read_safetensors(args.weights)
    model = build_model(cfg, tensors)
    onnx_path = f"{args.work}/fcn.onnx"
    onnx.save(model, onnx_path)
    model_bytes = model.SerializeToString()

    rng = np.random.default_rng(7)
    d = rng.uniform(0.0, 80.0, size=(1, 1, H, W)).astype(np.float32)
    z = rng.uniform(-3.0, 3.0, size=(1, 1, H, W)).astype(np.float32)
    x = np.concatenate([d, z], axis=1)
    x[:, :, rng.random((H, W)) < 0.2] = 0.0  # empty cells, as in a real point map
    x.astype("<f4").tofile(f"{args.work}/input.f32")

    subprocess.run(
        [args.bin, "forward", "--weights", args.weights, "--input", f"{args.work}/input.f32",
         "--output", f"{args.work}/ours.f32", "--iters", "1"],
        check=True,
        capture_output=True,
    )
    ours = np.fromfile(f"{args.work}/ours.f32", dtype="<f4")
    obj_ours, box_ours = ours[: 2 * H * W].reshape(1, 2, H, W), ours[2 * H * W :].reshape(1, -1, H, W)
    obj_ref, box_ref = session(model_bytes, 1).run(None, {"input": x})
    worst = 0.0
    for name, a, b in [("objectness", obj_ours, obj_ref), ("boxes", box_ours, box_ref)]:
        scale = float(np.max(np.abs(b)))
        rel = float(np.max(np.abs(a - b))) / scale
        worst = max(worst, rel)
        print(f"compare {name}: max|ours-ort| / max|ort| = {rel:.2e} (max|ort| = {scale:.3g})")
    if not worst <= 1e-4:
        raise SystemExit(f"outputs differ: relative error {worst:.2e} > 1e-4")

    macs = None
    ratios = {}
    for threads in (1, 2):
        sess = session(model_bytes, threads)
        ours_ms, ort_ms = [], []
        for _ in range(args.rounds):
            ours_ms.append(time_ours(args, threads, args.iters))
            ort_ms.append(time_ort(sess, x, args.iters))
        o, r = min(ours_ms), min(ort_ms)
        print(f"threads={threads} velofcn_ms={o:.3f} onnxruntime_ms={r:.3f} (best of {args.rounds} medians "
              f"of {args.iters}; all: ours {ours_ms}, ort {[round(v, 3) for v in ort_ms]})")
        ratios[threads] = o / r
    print(f"onnxruntime {ort.__version__}, onnx {onnx.__version__}")
    print(f"ratio_1t={ratios[1]:.3f} ratio_2t={ratios[2]:.3f}")


if __name__ == "__main__":
    main()
