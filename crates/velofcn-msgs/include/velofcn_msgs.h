/* velofcn_msgs.h: C layouts of the velofcn shared-memory messages.
 *
 * Mirrors crates/velofcn-msgs/src (Rust #[repr(C)] types). Kept in sync by the test
 * crates/velofcn-msgs/tests/c_header.rs, which compiles a program against this header and
 * compares every sizeof, offsetof and type name with the Rust side. Any change here or there
 * must bump VELOFCN_SCHEMA_VERSION and SCHEMA_VERSION together.
 *
 * Topics (iceoryx2 publish-subscribe services, user header = velofcn_FrameHeader; a deployment
 * prefix, [ipc] prefix, goes in front of each name):
 *   "velofcn/point_map"  payload: float[6 * rows * cols]  planes d, z, x, y, intensity, mask
 *   "velofcn/box_map"    payload: float[28 * rows * cols] planes objectness(2), boxes(24),
 *                        heading(2): P(faces along the cell's canonical box heading), P(the opposite way)
 *   "velofcn/detections" payload: velofcn_Detections
 *   "velofcn/tracks"     payload: velofcn_Tracks
 * The slice payloads have iceoryx2 type name "f32".
 *
 * The output contract (docs/output-contract.md has it in full):
 * - Byte order and floats: the host's (little-endian on x86-64 and aarch64), IEEE-754 binary32/64;
 *   layouts are C's natural alignment, no packing.
 * - Lidar (sensor) frame: the origin at the sensor's optical centre, x forward, y left, z up,
 *   right-handed, metres (KITTI's velodyne frame; the ground is about 1.73 m below the origin on
 *   the KITTI car). Every box, point and velocity below is in it. Angles are radians; yaw is about
 *   +z from +x toward +y.
 * - Clock: every *_ns stamp is CLOCK_MONOTONIC of the host, nanoseconds; 0 means "not stamped".
 *   All processes of one pipeline share the host, so stamps of different stages subtract.
 * - Maps: plane p of a rows x cols map starts at float p * rows * cols; a plane is row-major, row
 *   = elevation (row 0 the highest, [projection] elevation_range_deg max), column = azimuth
 *   (column 0 the leftmost, azimuth_fov_deg max, the +y side): the map reads like an image seen
 *   from the sensor (eq. 1 of the paper).
 */
#ifndef VELOFCN_MSGS_H
#define VELOFCN_MSGS_H

#include <stdint.h>

#define VELOFCN_SCHEMA_VERSION 3u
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

/* When one stage worked on one frame. */
typedef struct velofcn_StageStamp {
    uint64_t start_ns; /* CLOCK_MONOTONIC ns when the stage took the frame (its input received) */
    uint64_t end_ns;   /* CLOCK_MONOTONIC ns just before it published its output; >= start_ns */
} velofcn_StageStamp;

/* Cumulative counters of one stage's process, as they stood when it published this frame. */
typedef struct velofcn_StageStats {
    uint32_t pid;         /* process id of the stage; 0: no stage wrote this slot */
    uint32_t generation;  /* restart generation (velofcn launch adds 1 per restart) */
    uint64_t cpu_ns;      /* CPU time of the whole process so far, user + system, ns */
    uint64_t received;    /* input frames received since the process started */
    uint64_t dropped_in;  /* input frames missing from the sequence (overwritten, skipped, unjoined) */
    uint64_t rejected;    /* input samples rejected as malformed (schema, dimensions) */
    uint64_t published;   /* frames published since the process started, this one included */
    uint64_t dropped_out; /* frames this stage could not publish (no sample to loan, send failure) */
} velofcn_StageStats;

/* The user header of every sample of every topic. */
typedef struct velofcn_FrameHeader {
    uint32_t schema_version;  /* must equal VELOFCN_SCHEMA_VERSION; reject the sample otherwise */
    uint32_t planes;          /* maps: the payload's planes (6 or 28); detections, tracks: 0 */
    uint64_t seq;             /* frame number given by ingest: 0 at ingest's start, +1 per scan */
    uint64_t sensor_stamp_ns; /* CLOCK_MONOTONIC ns: a Velodyne source: when the turn's last point
                                 was fired; the simulator or a KITTI file: when ingest had the scan */
    uint32_t rows;            /* map rows (elevation), 64 in the shipped config */
    uint32_t cols;            /* map columns (azimuth), 512 in the shipped config */
    velofcn_StageStamp stamps[VELOFCN_MAX_STAGES]; /* indexed by VELOFCN_STAGE_* */
    velofcn_StageStats stats[VELOFCN_MAX_STAGES];  /* indexed by VELOFCN_STAGE_* */
} velofcn_FrameHeader;

/* Point-map planes (float, lidar frame): d = sqrt(x^2 + y^2) m; z, x, y m (the exact point of the
 * cell, the nearest return when several fall in it); intensity = reflectance 0..1; mask 1.0 where
 * a point fell in the cell, 0.0 where it is empty (every other plane is then 0.0).
 * Box-map planes (float): objectness 0 = P(background), 1 = P(vehicle) (softmax, sum 1); boxes
 * 2..25 = the 8 corners of the cell's box as offsets (m) from the cell's point in the point's
 * observation frame R = Rz(theta) Ry(phi) (eqs. 3-4 of the paper; corner order
 * velofcn_geom::CORNER_ORDER), meaningful only where P(vehicle) > 0.5; heading 26-27 as above
 * (both 0.5 from a model without the front/rear head). */

/* One vehicle box after NMS, lidar frame. */
typedef struct velofcn_Detection {
    float x, y, z;  /* the box's geometric centre (not KITTI's bottom centre), m */
    float length;   /* extent along the heading, m */
    float width;    /* extent across it, m */
    float height;   /* vertical extent, m (boxes are upright: no roll, no pitch) */
    float yaw;      /* heading of the length axis about +z from +x toward +y, rad, in (-pi, pi] */
    float score;    /* the rank score, >= 0, unbounded (the [detect.rank] product; 0.04-155 in the
                       demo); higher is surer; comparable within one configuration only.
                       Tracks: 1 */
    uint32_t support; /* candidate cells the box's pick removed (itself included).
                         Tracks: the frames the track was matched in */
    float heading_confidence; /* P(the vehicle faces along yaw, not yaw + pi), 0..1;
                                 0.5 = known up to a half-turn */
    float confidence; /* P(this box is a true car at BEV IoU >= 0.7), 0..1, calibrated on simulated
                         frames ([detect.confidence]; uncalibrated without it: the pick's vehicle
                         probability). Tracks: the last matched detection's */
} velofcn_Detection;

/* The detections of one frame, sorted by score, highest first. */
typedef struct velofcn_Detections {
    uint32_t count;     /* valid entries at the front of items (clamp to VELOFCN_MAX_DETECTIONS) */
    uint32_t truncated; /* detections that did not fit */
    velofcn_Detection items[VELOFCN_MAX_DETECTIONS]; /* entries at and after count: unspecified */
} velofcn_Detections;

/* One confirmed track, lidar frame. */
typedef struct velofcn_Track {
    uint64_t id;             /* stable while the track lives, from 1, unique per detect process */
    velofcn_Detection bbox;  /* the Kalman filter's box (see velofcn_Detection for the tracks' meaning
                                of score, support, confidence) */
    float vx, vy;            /* velocity over the lidar frame's x and y, m/s (the sensor's frame:
                                a moving sensor sees parked cars move) */
    uint32_t age;            /* frames since the track was started */
    uint32_t misses;         /* frames since its last match; 0 when matched this frame */
} velofcn_Track;

/* The tracks of one frame, sorted by id. */
typedef struct velofcn_Tracks {
    uint32_t count;     /* valid entries at the front of items (clamp to VELOFCN_MAX_TRACKS) */
    uint32_t truncated; /* tracks that did not fit */
    velofcn_Track items[VELOFCN_MAX_TRACKS];
} velofcn_Tracks;

#endif /* VELOFCN_MSGS_H */
