"""ctypes mirrors of velofcn's shared-memory messages (see ../../include/velofcn_msgs.h).

The layouts and iceoryx2 type names must equal the Rust types in velofcn-msgs; the Rust test
crates/velofcn-msgs/tests/python_layout.rs runs `python3 velofcn_msgs.py` and compares.

Units and frames (docs/output-contract.md has every field): boxes, points and velocities are in the
lidar (sensor) frame, x forward, y left, z up, metres, angles in radians (yaw about +z from +x toward
+y); every *_ns is CLOCK_MONOTONIC of the host in nanoseconds (0: not stamped); host byte order.
"""

import ctypes

SCHEMA_VERSION = 3
MAX_STAGES = 4
MAX_DETECTIONS = 128
MAX_TRACKS = 128
STAGE_NAMES = ["ingest", "infer", "detect", "spare"]
# Point-map planes in storage order (velofcn_geom::Plane): plane p of a rows x cols map starts at
# p * rows * cols floats.
POINT_MAP_PLANES = ["d", "z", "x", "y", "intensity", "mask"]
BOX_MAP_PLANES = 28


class StageStamp(ctypes.Structure):
    _fields_ = [
        ("start_ns", ctypes.c_uint64),  # CLOCK_MONOTONIC ns when the stage took the frame
        ("end_ns", ctypes.c_uint64),  # CLOCK_MONOTONIC ns just before it published
    ]

    @staticmethod
    def type_name() -> str:
        return "velofcn::StageStamp"


class StageStats(ctypes.Structure):
    _fields_ = [
        # Cumulative counters of the stage's process when it published this frame.
        ("pid", ctypes.c_uint32),  # 0: no stage wrote this slot
        ("generation", ctypes.c_uint32),  # restarts by velofcn launch
        ("cpu_ns", ctypes.c_uint64),  # CPU time of the process so far, user + system, ns
        ("received", ctypes.c_uint64),  # input frames
        ("dropped_in", ctypes.c_uint64),  # input frames missing from the sequence
        ("rejected", ctypes.c_uint64),  # malformed inputs
        ("published", ctypes.c_uint64),  # this frame included
        ("dropped_out", ctypes.c_uint64),  # frames it could not publish
    ]

    @staticmethod
    def type_name() -> str:
        return "velofcn::StageStats"


class FrameHeader(ctypes.Structure):
    _fields_ = [
        ("schema_version", ctypes.c_uint32),  # must equal SCHEMA_VERSION
        ("planes", ctypes.c_uint32),  # map planes (6 or 28); 0 on detections and tracks
        ("seq", ctypes.c_uint64),  # frame number from ingest, 0 at its start
        ("sensor_stamp_ns", ctypes.c_uint64),  # Velodyne: last point fired; files: scan read
        ("rows", ctypes.c_uint32),  # map rows (elevation, row 0 the highest)
        ("cols", ctypes.c_uint32),  # map columns (azimuth, column 0 the leftmost, +y side)
        ("stamps", StageStamp * MAX_STAGES),  # indexed by STAGE_NAMES
        ("stats", StageStats * MAX_STAGES),
    ]

    @staticmethod
    def type_name() -> str:
        return "velofcn::FrameHeader"


class Detection(ctypes.Structure):
    _fields_ = [
        ("x", ctypes.c_float),  # geometric centre, m, lidar frame
        ("y", ctypes.c_float),
        ("z", ctypes.c_float),
        ("length", ctypes.c_float),  # along the heading, m
        ("width", ctypes.c_float),  # across it, m
        ("height", ctypes.c_float),  # vertical, m (upright boxes)
        ("yaw", ctypes.c_float),  # rad about +z from +x toward +y, (-pi, pi]
        ("score", ctypes.c_float),  # rank score, >= 0, unbounded (tracks: 1)
        ("support", ctypes.c_uint32),  # candidate cells removed by the pick (tracks: hits)
        ("heading_confidence", ctypes.c_float),  # P(faces along yaw); 0.5: up to a half-turn
        # P(true car at BEV IoU >= 0.7), 0..1, calibrated on simulated frames ([detect.confidence]);
        # tracks: the last matched detection's
        ("confidence", ctypes.c_float),
    ]

    @staticmethod
    def type_name() -> str:
        return "velofcn::Detection"


class Detections(ctypes.Structure):
    _fields_ = [
        ("count", ctypes.c_uint32),
        ("truncated", ctypes.c_uint32),
        ("items", Detection * MAX_DETECTIONS),
    ]

    @staticmethod
    def type_name() -> str:
        return "velofcn::Detections"


class Track(ctypes.Structure):
    _fields_ = [
        ("id", ctypes.c_uint64),  # from 1, unique per detect process
        ("bbox", Detection),  # the Kalman filter's box
        ("vx", ctypes.c_float),  # m/s along the lidar frame's x (relative to the sensor)
        ("vy", ctypes.c_float),  # m/s along y
        ("age", ctypes.c_uint32),  # frames since the track started
        ("misses", ctypes.c_uint32),  # frames since its last match
    ]

    @staticmethod
    def type_name() -> str:
        return "velofcn::Track"


class Tracks(ctypes.Structure):
    _fields_ = [
        ("count", ctypes.c_uint32),
        ("truncated", ctypes.c_uint32),
        ("items", Track * MAX_TRACKS),
    ]

    @staticmethod
    def type_name() -> str:
        return "velofcn::Tracks"


ALL = [StageStamp, StageStats, FrameHeader, Detection, Detections, Track, Tracks]

if __name__ == "__main__":
    # One line per type: name size alignment then field offsets, for the Rust layout test.
    for t in ALL:
        offs = " ".join(f"{f}={getattr(t, f).offset}" for f, _ in t._fields_)
        print(f"{t.__name__} {t.type_name()} {ctypes.sizeof(t)} {ctypes.alignment(t)} {offs}")
    print("planes " + " ".join(POINT_MAP_PLANES) + f" box={BOX_MAP_PLANES}")
