#!/usr/bin/env python3
"""Prints velofcn detections received over Zenoh from velofcn-bridge, with their latency.

    pip install eclipse-zenoh==1.10.2
    python3 zenoh_consumer.py [--endpoint tcp/127.0.0.1:7447] [--prefix P] [--frames N] [--timeout S]

Built only on eclipse-zenoh from PyPI and the standard library: the bridge's payload is one JSON
object per sample (schema 1, fields and units in services/README.md, "Zenoh bridge"), so no copy of
velofcn's C layout is needed. The session is a client of --endpoint with multicast scouting and
gossip off, so nothing but that endpoint is contacted. The latency is from the frame's sensor
stamp (CLOCK_MONOTONIC of the pipeline's host) to receipt here; it is meaningful on the same host,
where time.clock_gettime_ns(time.CLOCK_MONOTONIC) is the same clock.

Exit status: 0 when --frames frames came (or any, with --frames 0 until the timeout), 1 on a
timeout before that, 2 when the endpoint could not be reached.
"""

import argparse
import json
import queue
import sys
import time

import zenoh

WIRE_SCHEMA = 1


def key(prefix: str, leaf: str) -> str:
    """velofcn/<prefix>/<leaf>, as the bridge names its keys (an empty prefix: velofcn/<leaf>)."""
    p = prefix.strip("/")
    return f"velofcn/{p}/{leaf}" if p else f"velofcn/{leaf}"


def config(endpoint: str) -> "zenoh.Config":
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("listen/endpoints", "[]")
    # Zenoh's stock config scouts by UDP multicast on the LAN: off, explicitly.
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    return conf


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--endpoint", default="tcp/127.0.0.1:7447")
    ap.add_argument("--prefix", default="")
    ap.add_argument("--frames", type=int, default=0, help="stop after N frames (0: until the timeout)")
    ap.add_argument("--timeout", type=float, default=30.0, help="give up after S seconds")
    a = ap.parse_args()

    start = time.monotonic()
    while True:
        try:
            session = zenoh.open(config(a.endpoint))
            break
        except Exception as e:  # the bridge is not listening yet
            if time.monotonic() - start > a.timeout:
                print(f"cannot reach {a.endpoint}: {e}", file=sys.stderr)
                return 2
            time.sleep(0.2)

    received: "queue.Queue[tuple[int, bytes]]" = queue.Queue()

    def on_sample(sample: "zenoh.Sample") -> None:
        # Stamped on receipt, before the queue.
        received.put((time.clock_gettime_ns(time.CLOCK_MONOTONIC), sample.payload.to_bytes()))

    sub = session.declare_subscriber(key(a.prefix, "detections"), on_sample)
    seen = 0
    try:
        while a.frames == 0 or seen < a.frames:
            left = a.timeout - (time.monotonic() - start)
            if left <= 0:
                break
            try:
                now, payload = received.get(timeout=min(left, 0.5))
            except queue.Empty:
                continue
            m = json.loads(payload)
            if m.get("schema") != WIRE_SCHEMA:
                print(f"skipping a message of schema {m.get('schema')}", file=sys.stderr)
                continue
            f = m["frame"]
            sensor = f["sensor_stamp_ns"]
            detect_end = f["stamps"]["detect"]["end_ns"]
            latency = (now - sensor) / 1e6 if sensor else float("nan")
            hop = (now - detect_end) / 1e6 if detect_end else float("nan")
            dets = m["detections"]
            print(
                f"frame {f['seq']}: {len(dets)} detections, latency {latency:.1f} ms from the sensor "
                f"({hop:.2f} ms from detect's publish)"
            )
            for d in dets:
                print(
                    f"  x={d['x']:.1f} y={d['y']:.1f} z={d['z']:.1f} l={d['length']:.1f} w={d['width']:.1f} "
                    f"h={d['height']:.1f} yaw={d['yaw']:.2f} score={d['score']:.2f} "
                    f"confidence={d.get('confidence', float('nan')):.2f}"
                )
            seen += 1
            sys.stdout.flush()
    finally:
        sub.undeclare()
        session.close()
    if (a.frames and seen < a.frames) or seen == 0:
        print(f"timeout after {seen} frames", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
