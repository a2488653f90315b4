"""ctypes mirrors of velofcn's shared-memory messages (see ../../include/velofcn_msgs.h).

The layouts and iceoryx2 type names must equal the Rust types in velofcn-msgs; the Rust test
crates/velofcn-msgs/tests/python_layout.rs runs `python3 velofcn_msgs.py` and compares.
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
    _fields_ = [("start_ns", ctypes.c_uint64), ("end_ns", ctypes.c_uint64)]

    @staticmethod
    def type_name() -> str:
        return "velofcn::StageStamp"


class StageStats(ctypes.Structure):
    _fields_ = [
        ("pid", ctypes.c_uint32),
        ("generation", ctypes.c_uint32),
        ("cpu_ns", ctypes.c_uint64),
        ("received", ctypes.c_uint64),
        ("dropped_in", ctypes.c_uint64),
        ("rejected", ctypes.c_uint64),
        ("published", ctypes.c_uint64),
        ("dropped_out", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "velofcn::StageStats"


class FrameHeader(ctypes.Structure):
    _fields_ = [
        ("schema_version", ctypes.c_uint32),
        ("planes", ctypes.c_uint32),
        ("seq", ctypes.c_uint64),
        ("sensor_stamp_ns", ctypes.c_uint64),
        ("rows", ctypes.c_uint32),
        ("cols", ctypes.c_uint32),
        ("stamps", StageStamp * MAX_STAGES),
        ("stats", StageStats * MAX_STAGES),
    ]

    @staticmethod
    def type_name() -> str:
        return "velofcn::FrameHeader"


class Detection(ctypes.Structure):
    _fields_ = [
        ("x", ctypes.c_float),
        ("y", ctypes.c_float),
        ("z", ctypes.c_float),
        ("length", ctypes.c_float),
        ("width", ctypes.c_float),
        ("height", ctypes.c_float),
        ("yaw", ctypes.c_float),
        ("score", ctypes.c_float),
        ("support", ctypes.c_uint32),
        ("heading_confidence", ctypes.c_float),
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
        ("id", ctypes.c_uint64),
        ("bbox", Detection),
        ("vx", ctypes.c_float),
        ("vy", ctypes.c_float),
        ("age", ctypes.c_uint32),
        ("misses", ctypes.c_uint32),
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
