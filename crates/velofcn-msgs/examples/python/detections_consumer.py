#!/usr/bin/env python3
"""Prints velofcn detections from a running pipeline, on iceoryx2's own Python bindings.

    pip install iceoryx2
    python3 detections_consumer.py [--prefix P] [--frames N] [--timeout S]

It only opens existing services (it never creates or reconfigures one), so it can join and leave
beside a running pipeline without the pipeline changing or restarting. Samples are read in place
from shared memory through ctypes views (velofcn_msgs.py mirrors the C header).
"""

import argparse
import sys
import time

import iceoryx2 as iox2

from velofcn_msgs import SCHEMA_VERSION, STAGE_NAMES, Detections, FrameHeader


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--prefix", default="")
    ap.add_argument("--frames", type=int, default=0, help="stop after N frames (0: forever)")
    ap.add_argument("--timeout", type=float, default=0.0, help="give up after S seconds (0: never)")
    a = ap.parse_args()

    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    node = iox2.NodeBuilder.new().signal_handling_mode(iox2.SignalHandlingMode.Disabled).create(iox2.ServiceType.Ipc)
    name = iox2.ServiceName.new(a.prefix + "velofcn/detections")
    start = time.monotonic()
    while True:
        try:
            service = node.service_builder(name).publish_subscribe(Detections).user_header(FrameHeader).open()
            event = node.service_builder(name).event().open()
            break
        except Exception as e:  # the pipeline is not up yet
            if a.timeout and time.monotonic() - start > a.timeout:
                print(f"no pipeline: {e}", file=sys.stderr)
                return 2
            time.sleep(0.1)
    subscriber = service.subscriber_builder().create()
    listener = event.listener_builder().create()
    seen = 0
    while a.frames == 0 or seen < a.frames:
        if a.timeout and time.monotonic() - start > a.timeout:
            print(f"timeout after {seen} frames", file=sys.stderr)
            return 1
        listener.timed_wait(iox2.Duration.from_millis(100))
        while True:
            sample = subscriber.receive()
            if sample is None:
                break
            h = sample.user_header().contents
            if h.schema_version != SCHEMA_VERSION:
                print(f"skipping sample of schema {h.schema_version}", file=sys.stderr)
                continue
            d = sample.payload().contents
            n = min(d.count, len(d.items))
            now = time.clock_gettime_ns(time.CLOCK_MONOTONIC)
            e2e_ms = (now - h.sensor_stamp_ns) / 1e6 if h.sensor_stamp_ns else float("nan")
            stages = " ".join(
                f"{STAGE_NAMES[i]}={(h.stamps[i].end_ns - h.stamps[i].start_ns) / 1e6:.1f}ms" for i in range(3)
            )
            print(f"frame {h.seq}: {n} detections, sensor->here {e2e_ms:.1f} ms ({stages})")
            for b in d.items[:n]:
                print(f"  x={b.x:.1f} y={b.y:.1f} z={b.z:.1f} l={b.length:.1f} w={b.width:.1f} "
                      f"h={b.height:.1f} yaw={b.yaw:.2f} score={b.score:.2f} confidence={b.confidence:.2f}")
            seen += 1
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
