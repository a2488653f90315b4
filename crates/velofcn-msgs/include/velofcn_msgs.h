/* velofcn_msgs.h: C layouts of the velofcn shared-memory messages.
 *
 * Mirrors crates/velofcn-msgs/src (Rust #[repr(C)] types). Kept in sync by the test
 * crates/velofcn-msgs/tests/c_header.rs, which compiles a program against this header and
 * compares every sizeof, offsetof and type name with the Rust side. Any change here or there
 * must bump VELOFCN_SCHEMA_VERSION and SCHEMA_VERSION together.
 *
 * Topics (iceoryx2 publish-subscribe services, user header = velofcn_FrameHeader):
 *   "velofcn/point_map"  payload: float[6 * rows * cols]  planes d, z, x, y, intensity, mask
 *   "velofcn/box_map"    payload: float[28 * rows * cols] planes objectness(2), boxes(24),
 *                        heading(2): P(faces along the cell's canonical box heading), P(the opposite way)
 *   "velofcn/detections" payload: velofcn_Detections
 *   "velofcn/tracks"     payload: velofcn_Tracks
 * The slice payloads have iceoryx2 type name "f32".
 */
#ifndef VELOFCN_MSGS_H
#define VELOFCN_MSGS_H

#include <stdint.h>

#define VELOFCN_SCHEMA_VERSION 2u
#define VELOFCN_MAX_STAGES 4
#define VELOFCN_MAX_DETECTIONS 128
#define VELOFCN_MAX_TRACKS 128
#define VELOFCN_POINT_MAP_PLANES 6
#define VELOFCN_BOX_MAP_PLANES 28

/* Point-map planes (velofcn_geom::Plane): plane p of a rows x cols map starts at p * rows * cols */
#define VELOFCN_PLANE_D 0
#define VELOFCN_PLANE_Z 1
#define VELOFCN_PLANE_X 2
#define VELOFCN_PLANE_Y 3
#define VELOFCN_PLANE_INTENSITY 4
#define VELOFCN_PLANE_MASK 5

/* Stage slots */
#define VELOFCN_STAGE_INGEST 0
#define VELOFCN_STAGE_INFER 1
#define VELOFCN_STAGE_DETECT 2

/* iceoryx2 type names */
#define VELOFCN_TYPE_NAME_StageStamp "velofcn::StageStamp"
#define VELOFCN_TYPE_NAME_StageStats "velofcn::StageStats"
#define VELOFCN_TYPE_NAME_FrameHeader "velofcn::FrameHeader"
#define VELOFCN_TYPE_NAME_Detection "velofcn::Detection"
#define VELOFCN_TYPE_NAME_Detections "velofcn::Detections"
#define VELOFCN_TYPE_NAME_Track "velofcn::Track"
#define VELOFCN_TYPE_NAME_Tracks "velofcn::Tracks"

typedef struct velofcn_StageStamp {
    uint64_t start_ns; /* CLOCK_MONOTONIC */
    uint64_t end_ns;
} velofcn_StageStamp;

typedef struct velofcn_StageStats {
    uint32_t pid;
    uint32_t generation;
    uint64_t cpu_ns;
    uint64_t received;
    uint64_t dropped_in;
    uint64_t rejected;
    uint64_t published;
    uint64_t dropped_out;
} velofcn_StageStats;

typedef struct velofcn_FrameHeader {
    uint32_t schema_version;
    uint32_t planes;
    uint64_t seq;
    uint64_t sensor_stamp_ns;
    uint32_t rows;
    uint32_t cols;
    velofcn_StageStamp stamps[VELOFCN_MAX_STAGES];
    velofcn_StageStats stats[VELOFCN_MAX_STAGES];
} velofcn_FrameHeader;

typedef struct velofcn_Detection {
    float x, y, z;
    float length, width, height;
    float yaw;
    float score;
    uint32_t support;
    float heading_confidence; /* P(the vehicle faces along yaw); 0.5 = known up to a half-turn */
} velofcn_Detection;

typedef struct velofcn_Detections {
    uint32_t count;
    uint32_t truncated;
    velofcn_Detection items[VELOFCN_MAX_DETECTIONS];
} velofcn_Detections;

typedef struct velofcn_Track {
    uint64_t id;
    velofcn_Detection bbox;
    float vx, vy;
    uint32_t age;
    uint32_t misses;
} velofcn_Track;

typedef struct velofcn_Tracks {
    uint32_t count;
    uint32_t truncated;
    velofcn_Track items[VELOFCN_MAX_TRACKS];
} velofcn_Tracks;

#endif /* VELOFCN_MSGS_H */
