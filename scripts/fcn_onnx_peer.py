"""Runs the ONNX model that velofcn's exporter wrote (`velofcn export`, or the velofcn-onnx crate's `onnx-export`
example) on onnxruntime, compares it with velofcn-fcn's output for the same weights and input, and times both
engines at 1 and 2 threads.

Called by scripts/bench-fcn-vs-onnxruntime; prints `ratio_1t=R1 ratio_2t=R2` (ours / onnxruntime) last.
"""
import argparse
import re
import statistics
import os
import subprocess
import time

import numpy as np
import onnxruntime as ort

H, W = 64, 512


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


def time_ours(args, threads, iters, sparse=False):
    cmd = [args.bin, "forward", "--weights", args.weights, "--input", f"{args.work}/input.f32",
           "--threads", str(threads), "--iters", str(iters)]
    out = subprocess.run(cmd + (["--sparse"] if sparse else []), check=True, capture_output=True,
                         text=True).stdout
    if sparse:
        print("  " + re.search(r"sparse box head: .*", out).group(0))
    return float(re.search(r"median_ms=([0-9.]+)", out).group(1))


def cpu_facts():
    model, flags = "unknown", set()
    with open("/proc/cpuinfo") as f:
        for line in f:
            key, _, value = line.partition(":")
            if key.strip() == "model name" and model == "unknown":
                model = value.strip()
            elif key.strip() == "flags":
                flags = set(value.split())
    avx512 = sorted(f for f in flags if f.startswith("avx512"))
    isa = "AVX-512 (" + " ".join(avx512) + ")" if avx512 else ("AVX2+FMA, no AVX-512" if "avx2" in flags else "no AVX2")
    return model, isa


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--weights", required=True)
    ap.add_argument("--map", help="input point map, raw f32 [1, 2, 64, 512] (default: uniform noise)")
    ap.add_argument("--onnx", required=True, help="the exporter's model of --weights")
    ap.add_argument("--work", required=True)
    ap.add_argument("--iters", type=int, default=50)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()

    with open(args.onnx, "rb") as f:
        model_bytes = f.read()
    try:
        import onnx

        onnx.checker.check_model(onnx.load_from_string(model_bytes), full_check=True)
        onnx_version = onnx.__version__
    except ImportError:
        onnx_version = "not installed, checker skipped"

    if args.map:
        x = np.fromfile(args.map, dtype="<f4").reshape(1, 2, H, W)
    else:
        rng = np.random.default_rng(7)
        d = rng.uniform(0.0, 80.0, size=(1, 1, H, W)).astype(np.float32)
        z = rng.uniform(-3.0, 3.0, size=(1, 1, H, W)).astype(np.float32)
        x = np.concatenate([d, z], axis=1)
        x[:, :, rng.random((H, W)) < 0.2] = 0.0  # empty cells, as in a real point map
    model, isa = cpu_facts()
    print(f"cpu=\"{model}\" isa={isa} cores={os.cpu_count()}")
    x.astype("<f4").tofile(f"{args.work}/input.f32")

    subprocess.run(
        [args.bin, "forward", "--weights", args.weights, "--input", f"{args.work}/input.f32",
         "--output", f"{args.work}/ours.f32", "--iters", "1"],
        check=True,
        capture_output=True,
    )
    ours = np.fromfile(f"{args.work}/ours.f32", dtype="<f4")
    obj_ours, box_ours = ours[: 2 * H * W].reshape(1, 2, H, W), ours[2 * H * W :].reshape(1, -1, H, W)
    sess1 = session(model_bytes, 1)
    shape = sess1.get_inputs()[0].shape
    if shape != [1, 2, H, W]:
        raise SystemExit(f"{args.onnx}: input shape {shape}, expected [1, 2, {H}, {W}]")
    obj_ref, box_ref = sess1.run(None, {"input": x})
    worst = 0.0
    for name, a, b in [("objectness", obj_ours, obj_ref), ("boxes", box_ours, box_ref)]:
        scale = float(np.max(np.abs(b)))
        rel = float(np.max(np.abs(a - b))) / scale
        worst = max(worst, rel)
        print(f"compare {name}: max|ours-ort| / max|ort| = {rel:.2e} (max|ort| = {scale:.3g})")
    if not worst <= 1e-4:
        raise SystemExit(f"outputs differ: relative error {worst:.2e} > 1e-4")

    ratios, sparse_ratios = {}, {}
    for threads in (1, 2):
        sess = session(model_bytes, threads)
        ours_ms, sparse_ms, ort_ms = [], [], []
        for _ in range(args.rounds):
            ours_ms.append(time_ours(args, threads, args.iters))
            sparse_ms.append(time_ours(args, threads, args.iters, sparse=True))
            ort_ms.append(time_ort(sess, x, args.iters))
        o, sp, r = min(ours_ms), min(sparse_ms), min(ort_ms)
        print(f"threads={threads} velofcn_ms={o:.3f} velofcn_sparse_ms={sp:.3f} onnxruntime_ms={r:.3f} (best of "
              f"{args.rounds} medians of {args.iters}; all: ours {ours_ms}, sparse {sparse_ms}, "
              f"ort {[round(v, 3) for v in ort_ms]})")
        ratios[threads] = o / r
        sparse_ratios[threads] = sp / r
    print(f"onnxruntime {ort.__version__}, onnx {onnx_version}")
    print(f"sparse_ratio_1t={sparse_ratios[1]:.3f} sparse_ratio_2t={sparse_ratios[2]:.3f}")
    print(f"ratio_1t={ratios[1]:.3f} ratio_2t={ratios[2]:.3f}")


if __name__ == "__main__":
    main()
