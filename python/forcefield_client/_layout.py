"""Byte layouts of docs/protocol.md, version 1, as constants and NumPy dtypes.

Every offset here is transcribed from the tables of docs/protocol.md; tests/python_client
parses those tables and compares them with these constants, so a change to either side fails a
test. All fields are little-endian.
"""

import struct

import numpy as np

# ---------------------------------------------------------------------------------------------
# Depth frame, versions 1 and 2 (ingest plane): a 160-byte header, in version 2 the joint state
# (joint_count f64), then the pixels.
FRAME_MAGIC = b"FFDF"
FRAME_VERSION = 1              # without joints
FRAME_VERSION_WITH_JOINTS = 2  # joint_count >= 1 f64 positions after the header
FRAME_HEADER_BYTES = 160
MAX_FRAME_JOINTS = 32
MAX_JOINT_ABS = 1000.0         # |q|, radians (metres for a prismatic joint)
ENCODING_16UC1 = 1  # uint16 raw depth, metres = raw / depth_scale, 0 = invalid
ENCODING_32FC1 = 2  # float32 metres, NaN / inf / <= 0 = invalid

# (offset, struct format, field) in table order.
FRAME_FIELDS = (
    (0, "4s", "magic"),
    (4, "<H", "version"),
    (6, "<H", "header_bytes"),
    (8, "<I", "camera_id"),
    (12, "<I", "encoding"),
    (16, "<Q", "frame_seq"),
    (24, "<q", "stamp_ns"),
    (32, "<I", "width"),
    (36, "<I", "height"),
    (40, "<I", "joint_count"),
    (44, "<I", "reserved"),
    (48, "<d", "depth_scale"),
    (56, "<d", "fx"),
    (64, "<d", "fy"),
    (72, "<d", "cx"),
    (80, "<d", "cy"),
    (88, "<d", "min_depth_m"),
    (96, "<d", "max_depth_m"),
    (104, "<3d", "t_W_C"),
    (128, "<4d", "q_W_C"),
)
# The whole header as one struct format: "<" packs the fields back to back without padding, and
# the offsets above are contiguous: 4s H H I I Q q I I I I, then 7 + 3 + 4 doubles.
FRAME_HEADER_FORMAT = "<4sHHIIQqIIII14d"

# Bounds of the depth frame (the decoder's, host/protocol/frame_message.h).
MAX_FRAME_SIDE_PX = 8192
MAX_FRAME_PIXELS = 4096 * 4096
MAX_FOCAL_LENGTH_PX = 1e6
MIN_DEPTH_SCALE = 1.0
MAX_DEPTH_SCALE = 1e6
MAX_DEPTH_RANGE_M = 1000.0
MAX_CAMERA_TRANSLATION_M = 1000.0
QUATERNION_NORM_TOLERANCE = 1e-3

# ---------------------------------------------------------------------------------------------
# Control plane.
CONTROL_VERSION = 1
MAX_CONTROL_REQUEST_BYTES = 65536
MAX_SAVE_DIR_BYTES = 4096
MAX_SET_POINTS = 64
MAX_POINT_NORM_M = 10.0
MAX_T_L_R_NORM_M = 10.0

# ---------------------------------------------------------------------------------------------
# Real-time plane, version 1 (POSIX shared memory).
SEGMENT_MAGIC = b"FFRT"
SEGMENT_VERSION = 1
SEGMENT_HEADER_BYTES = 256
SEGMENT_SET_BYTES = 8192
SEGMENT_SETS_OFFSET = 256
SEGMENT_MAX_POINTS = 64  # the slot layout below has room for exactly this many points
SEGMENT_DEFAULT_MAX_SETS = 16

# Segment header (offset 0).
HDR_MAGIC = 0          # 4 x u8
HDR_VERSION = 4        # u16
HDR_HEADER_BYTES = 6   # u16
HDR_MAX_SETS = 8       # u32
HDR_MAX_POINTS = 12    # u32
HDR_SEGMENT_BYTES = 16  # u64
HDR_SET_BYTES = 24     # u64
HDR_SETS_OFFSET = 32   # u64
HDR_SERVICE_PID = 40   # u32
HDR_SERVICE_STATE = 44  # u32, atomic: 0 starting, 1 serving, 2 stopped
HDR_HEARTBEAT_NS = 48  # i64, atomic, CLOCK_MONOTONIC
HDR_DOORBELL = 56      # u32, atomic, futex word
HDR_SERVICE_SLEEPING = 60  # u32, atomic
HDR_STALE_AFTER_NS = 64  # i64
HDR_RESERVED = 72      # 184 x u8

SERVICE_STARTING = 0
SERVICE_SERVING = 1
SERVICE_STOPPED = 2
SERVICE_GONE_AFTER_NS = 1_000_000_000  # heartbeat older than 1 s: the service is gone

# Set slot s at SEGMENT_SETS_OFFSET + s * SEGMENT_SET_BYTES.
SLOT_STATE = 0         # u32, atomic: 0 free, 1 active
SLOT_POINT_COUNT = 4   # u32
SLOT_GENERATION = 8    # u32, atomic
SLOT_OWNER_PID = 12    # u32
SLOT_NAME = 16         # 32 x u8, NUL-padded UTF-8
SLOT_T_L_R = 64        # 3 x f64
SLOT_Q_L_R = 88        # 4 x f64
SLOT_P_L = 128         # 64 x 3 x f64
SLOT_POSE_CHANNEL = 1664
SLOT_RESULT_CHANNEL = 1856
SLOT_RESERVED_FROM = 7232
SLOT_FREE = 0
SLOT_ACTIVE = 1

# A double-buffered seqlock channel: published, reserved, then two (seq, payload) slots.
CH_PUBLISHED = 0
CH_SLOT0_SEQ = 16


def channel_slot_seq_offset(slot, payload_bytes):
    """Offset of slot `slot`'s seq word (0 or 1) inside a channel whose payload is `payload_bytes`."""
    return CH_SLOT0_SEQ + slot * (8 + payload_bytes)


def channel_bytes(payload_bytes):
    """Size of a channel with two slots of `payload_bytes`."""
    return 16 + 2 * (8 + payload_bytes)


POSE_PAYLOAD_DTYPE = np.dtype(
    [
        ("pose_seq", "<u8"),
        ("stamp_ns", "<i8"),
        ("t_W_L", "<f8", (3,)),
        ("q_W_L", "<f8", (4,)),
    ]
)
POSE_PAYLOAD_BYTES = 72

RESULT_POINT_DTYPE = np.dtype(
    [
        ("force_W", "<f8", (3,)),
        ("distance_m", "<f8"),
        ("status", "<u4"),
        ("observed_count", "<u4"),
    ]
)
RESULT_PAYLOAD_DTYPE = np.dtype(
    [
        ("pose_seq", "<u8"),
        ("pose_stamp_ns", "<i8"),
        ("computed_ns", "<i8"),
        ("map_frames", "<u8"),
        ("map_stamp_ns", "<i8"),
        ("generation", "<u4"),
        ("point_count", "<u4"),
        ("flags", "<u4"),
        ("n_cp", "<u4"),
        ("force_R", "<f8", (3,)),
        ("torque_R", "<f8", (3,)),
        ("wrench_scale", "<f8"),
        ("points", RESULT_POINT_DTYPE, (SEGMENT_MAX_POINTS,)),
    ]
)
RESULT_PAYLOAD_BYTES = 2672
RESULT_POINTS_OFFSET = 112
RESULT_FLAG_POSE_INVALID = 1 << 0
RESULT_FLAG_MAP_CHANGED = 1 << 1

assert struct.calcsize(FRAME_HEADER_FORMAT) == FRAME_HEADER_BYTES
assert RESULT_POINT_DTYPE.itemsize == 40
assert POSE_PAYLOAD_DTYPE.itemsize == POSE_PAYLOAD_BYTES
assert RESULT_PAYLOAD_DTYPE.itemsize == RESULT_PAYLOAD_BYTES
assert RESULT_PAYLOAD_DTYPE.fields["points"][1] == RESULT_POINTS_OFFSET
assert SLOT_P_L + SEGMENT_MAX_POINTS * 3 * 8 == SLOT_POSE_CHANNEL
assert SLOT_POSE_CHANNEL + channel_bytes(POSE_PAYLOAD_BYTES) <= SLOT_RESULT_CHANNEL
assert SLOT_RESULT_CHANNEL + channel_bytes(RESULT_PAYLOAD_BYTES) == SLOT_RESERVED_FROM
