#!/usr/bin/env bash
# Seeds corpus/TARGET/ from the repository's fixtures (run from anywhere; corpus/ stays out of git).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$here/../.."
c="$here/corpus"
mkdir -p "$c"/{kitti_label,kitti_calib,kitti_velodyne,pipeline_config,fcn_model,velodyne_yaml,velodyne_dbxml,msgs_layout}
k="$root/crates/velofcn-kitti/tests/fixtures/training"
for f in "$k"/label_2/*.txt; do cp "$f" "$c/kitti_label/"; done
for f in "$k"/calib/*.txt; do cp "$f" "$c/kitti_calib/"; done
# the first 64 points of each scan (libFuzzer keeps inputs short anyway), and an empty scan
for f in "$k"/velodyne/*.bin; do head -c 1024 "$f" > "$c/kitti_velodyne/$(basename "$f")"; done
: > "$c/kitti_velodyne/empty.bin"
cp "$root/config/pipeline.toml" "$c/pipeline_config/"
cal="$root/crates/velofcn-velodyne/fixtures/calibration"
cp "$cal"/*.yaml "$c/velodyne_yaml/"
cp "$cal"/*.xml "$c/velodyne_dbxml/"
# fcn_model: first byte odd = raw file, even = byte edits of the target's built-in Fcn::init model.
printf '\x00' > "$c/fcn_model/edit-none"
printf '\x00\x80' > "$c/fcn_model/edit-cut-half"
printf '\x00\x00\x00\xff' > "$c/fcn_model/edit-header-len"
# a raw tiny model: the shipped model's config with 2-channel hidden layers, zero weights
python3 - "$root/models/velofcn-sim.safetensors" "$c/fcn_model/raw-tiny-model" <<'PY'
import json, struct, sys
src, dst = sys.argv[1], sys.argv[2]
b = open(src, "rb").read()
n = struct.unpack("<Q", b[:8])[0]
cfg = json.loads(json.loads(b[8:8 + n])["__metadata__"]["config"])
for l in ["conv1", "conv2", "conv3", "deconv4", "deconv5a", "deconv5b"]:
    cfg[l]["out_channels"] = 2
o = lambda l: cfg[l]["out_channels"]
cin = {"conv1": 2, "conv2": o("conv1"), "conv3": o("conv2"), "deconv4": o("conv3"),
       "deconv5a": o("conv2") + o("deconv4"), "deconv5b": o("conv2") + o("deconv4"),
       "deconv6a": o("conv1") + o("deconv5a"), "deconv6b": o("conv1") + o("deconv5b")}
head, data = {"__metadata__": {"config": json.dumps(cfg, separators=(",", ":"))}}, b""
for l in sorted(cin):
    kh, kw = cfg[l]["kernel"]
    w = [cin[l], o(l), kh, kw] if l.startswith("de") else [o(l), cin[l], kh, kw]
    for name, shape in ((l + ".bias", [o(l)]), (l + ".weight", w)):
        size = 4
        for d in shape:
            size *= d
        head[name] = {"dtype": "F32", "shape": shape, "data_offsets": [len(data), len(data) + size]}
        data += b"\0" * size
h = json.dumps(head, separators=(",", ":")).encode()
h += b" " * (-len(h) % 8)
open(dst, "wb").write(b"\x01" + struct.pack("<Q", len(h)) + h + data)
PY
head -c 8 /dev/zero > "$c/msgs_layout/zeros"
head -c 200 /dev/zero | tr '\0' '\1' > "$c/msgs_layout/ones"
for d in "$c"/*/; do echo "$(basename "$d"): $(ls "$d" | wc -l) seeds"; done
