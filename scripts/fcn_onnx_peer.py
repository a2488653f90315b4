"""Runs the ONNX model that velofcn's exporter wrote (`velofcn export`, or the velofcn-onnx crate's `onnx-export`
example) on onnxruntime, compares it with velofcn-fcn's output for the same weights and input, and times both
engines at 1 and 2 threads.

With --calib (simulated point maps), also quantizes the ONNX model with onnxruntime's own static int8
quantization (`quantize_static`, QDQ, u8 activations and s8 per-channel weights, calibrated on those maps) and
times it against velofcn's int8 trunk (`fcn-bench forward --int8`, calibrated on the same maps).

Called by scripts/bench-fcn-vs-onnxruntime; prints `ratio_1t=R1 ratio_2t=R2` (ours / onnxruntime, f32) last,
followed on the same line by `int8_ratio_1t=... int8_ratio_2t=...` with --calib.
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


def int8_flags(args):
    return ["--int8", "--calib", *args.calib]


def time_ours(args, threads, iters, sparse=False, int8=False):
    cmd = [args.bin, "forward", "--weights", args.weights, "--input", f"{args.work}/input.f32",
           "--threads", str(threads), "--iters", str(iters)]
    cmd += (["--sparse"] if sparse else []) + (int8_flags(args) if int8 else [])
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    if sparse and not int8:
        print("  " + re.search(r"sparse box head: .*", out).group(0))
    return float(re.search(r"median_ms=([0-9.]+)", out).group(1))


class Maps:
    """onnxruntime's calibration reader over raw f32 point maps."""

    def __init__(self, paths):
        self.it = iter([{"input": np.fromfile(p, dtype="<f4").reshape(1, 2, H, W)} for p in paths])

    def get_next(self):
        return next(self.it, None)


def ort_int8(args):
    """The ONNX model quantized by onnxruntime (static, QDQ, per-channel s8 weights, u8 activations), every
    convolution and transposed convolution (the input scaling, a per-channel Mul, stays f32)."""
    from onnxruntime.quantization import QuantFormat, QuantType, quantize_static

    out = f"{args.work}/fcn-int8.onnx"
    quantize_static(args.onnx, out, Maps(args.calib), quant_format=QuantFormat.QDQ, per_channel=True,
                    activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                    op_types_to_quantize=["Conv", "ConvTranspose"])
    with open(out, "rb") as f:
        return f.read()


def compare(label, a_obj, a_box, b_obj, b_box):
    worst = 0.0
    for name, a, b in [("objectness", a_obj, b_obj), ("boxes", a_box, b_box)]:
        scale = float(np.max(np.abs(b)))
        rel = float(np.max(np.abs(a - b))) / scale
        worst = max(worst, rel)
        print(f"compare {label} {name}: max|a-b| / max|b| = {rel:.2e} (max|b| = {scale:.3g})")
    return worst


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
    ap.add_argument("--calib", nargs="*", default=[], help="point maps (raw f32) for the int8 calibration")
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
    worst = compare("ours-ort (f32)", obj_ours, box_ours, obj_ref, box_ref)
    if not worst <= 1e-4:
        raise SystemExit(f"outputs differ: relative error {worst:.2e} > 1e-4")
    q_bytes = None
    if args.calib:
        q_bytes = ort_int8(args)
        q_obj, q_box = session(q_bytes, 1).run(None, {"input": x})
        compare("ort int8 - ort f32", q_obj, q_box, obj_ref, box_ref)
        subprocess.run(
            [args.bin, "forward", "--weights", args.weights, "--input", f"{args.work}/input.f32",
             "--output", f"{args.work}/ours8.f32", "--iters", "1", *int8_flags(args)],
            check=True,
            capture_output=True,
        )
        ours8 = np.fromfile(f"{args.work}/ours8.f32", dtype="<f4")
        compare("ours int8 - ort f32", ours8[: 2 * H * W].reshape(1, 2, H, W),
                ours8[2 * H * W :].reshape(1, -1, H, W), obj_ref, box_ref)

    ratios, sparse_ratios, int8_ratios = {}, {}, {}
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
        if q_bytes is not None:
            qsess = session(q_bytes, threads)
            o8, sp8, r8 = [], [], []
            for _ in range(args.rounds):
                o8.append(time_ours(args, threads, args.iters, int8=True))
                sp8.append(time_ours(args, threads, args.iters, sparse=True, int8=True))
                r8.append(time_ort(qsess, x, args.iters))
            print(f"threads={threads} int8: velofcn_ms={min(o8):.3f} velofcn_sparse_ms={min(sp8):.3f} "
                  f"onnxruntime_qdq_ms={min(r8):.3f} (all: ours {o8}, sparse {sp8}, "
                  f"ort {[round(v, 3) for v in r8]})")
            int8_ratios[threads] = (min(o8) / min(r8), min(sp8) / min(r8))
    print(f"onnxruntime {ort.__version__}, onnx {onnx_version}")
    print(f"sparse_ratio_1t={sparse_ratios[1]:.3f} sparse_ratio_2t={sparse_ratios[2]:.3f}")
    if int8_ratios:
        print(f"int8_sparse_ratio_1t={int8_ratios[1][1]:.3f} int8_sparse_ratio_2t={int8_ratios[2][1]:.3f}")
    line = f"ratio_1t={ratios[1]:.3f} ratio_2t={ratios[2]:.3f}"
    if int8_ratios:
        line += f" int8_ratio_1t={int8_ratios[1][0]:.3f} int8_ratio_2t={int8_ratios[2][0]:.3f}"
    print(line)


if __name__ == "__main__":
    main()
