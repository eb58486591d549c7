"""The depth-frame message of the ingest plane (docs/protocol.md, "Depth frame, versions 1 and 2")."""

import math
import numbers
import struct
import sys
import time

import numpy as np

from . import _layout as L
from .transforms import pose_to_tq

# The defaults of `forcefield fuse` for a dataset without a depth range in camera.json.
DEFAULT_MIN_DEPTH_M = 0.0
DEFAULT_MAX_DEPTH_M = 10.0


def _real(value, what):
    if isinstance(value, bool) or not isinstance(value, (numbers.Real, np.floating, np.integer)):
        raise TypeError(f"{what} must be a real number, got {type(value).__name__}")
    return float(value)


def _uint(value, what, bits):
    if isinstance(value, bool) or not isinstance(value, (numbers.Integral, np.integer)):
        raise TypeError(f"{what} must be an integer, got {type(value).__name__}")
    v = int(value)
    if not 0 <= v < (1 << bits):
        raise ValueError(f"{what} must be in [0, 2^{bits}), got {v}")
    return v


def _intrinsics(K, intrinsics, width, height):
    if (K is None) == (intrinsics is None):
        raise TypeError("give exactly one of K (a 3x3 camera matrix) and intrinsics (fx, fy, cx, cy), in pixels")
    if K is not None:
        try:
            k = np.asarray(K, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError(f"K must be a 3x3 array of numbers, got {type(K).__name__}") from None
        if k.shape != (3, 3):
            raise ValueError(f"K must be a 3x3 camera matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], got shape {k.shape}")
        if k[0, 1] != 0 or k[1, 0] != 0 or k[2, 0] != 0 or k[2, 1] != 0 or k[2, 2] != 1:
            raise ValueError("K must be a pinhole camera matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] "
                             f"(no skew, last row 0 0 1), got {k.tolist()}")
        fx, fy, cx, cy = (float(v) for v in (k[0, 0], k[1, 1], k[0, 2], k[1, 2]))
    else:
        if isinstance(intrinsics, (str, bytes)) or not hasattr(intrinsics, "__len__") or len(intrinsics) != 4:
            raise TypeError("intrinsics must be a sequence (fx, fy, cx, cy) of 4 numbers, pixels")
        fx, fy, cx, cy = (_real(v, f"intrinsics[{i}] ({n})") for i, (v, n) in
                          enumerate(zip(intrinsics, ("fx", "fy", "cx", "cy"))))
    for v, n in ((fx, "fx"), (fy, "fy")):
        # > 0 as the decoder reads it: at least the smallest normal double (DBL_MIN)
        if not (math.isfinite(v) and sys.float_info.min <= v <= L.MAX_FOCAL_LENGTH_PX):
            raise ValueError(f"{n} must be finite and in (0, 1e6] pixels, got {v!r}")
    if not (math.isfinite(cx) and -width <= cx <= 2 * width):
        raise ValueError(f"cx must be finite and in [-width, 2*width] = [{-width}, {2 * width}] pixels, got {cx!r}")
    if not (math.isfinite(cy) and -height <= cy <= 2 * height):
        raise ValueError(f"cy must be finite and in [-height, 2*height] = [{-height}, {2 * height}] pixels, got {cy!r}")
    return fx, fy, cx, cy


def encode_frame(depth, *, T_W_C, K=None, intrinsics=None, depth_scale=None, stamp_ns=None, frame_seq=0,
                 camera_id=0, min_depth_m=DEFAULT_MIN_DEPTH_M, max_depth_m=DEFAULT_MAX_DEPTH_M, joints=None):
    """Encodes one depth frame as the ingest plane's message: the 160-byte header, the joint state
    if given (version 2; version 1 without), then the pixels.

    depth        a NumPy array of shape (height, width), C-contiguous (row-major, no padding):
                 dtype uint16 = raw sensor units (encoding 16UC1, 0 = invalid; needs depth_scale),
                 or float32 = metres (encoding 32FC1; NaN, +-inf, <= 0 = invalid). Little-endian
                 (the native order on x86-64 and AArch64). 1 ... 8192 pixels per side, at most
                 4096^2 pixels.
    T_W_C        the camera pose, camera -> world (p_W = R p_C + t): a 4x4 rigid transform, or a
                 pair (t_W_C in metres, q_W_C as x, y, z, w); |t| <= 1000 m.
    K            the 3x3 pinhole matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] in pixels (ROS
                 CameraInfo.K), or instead
    intrinsics   (fx, fy, cx, cy) in pixels. fx, fy in (0, 1e6]; cx in [-w, 2w], cy in [-h, 2h].
    depth_scale  16UC1 only: raw units per metre, in [1, 1e6] (1000 = millimetres, 5000 = TUM).
    stamp_ns     the sensor timestamp, nanoseconds on the sender's clock (default: now, by
                 CLOCK_MONOTONIC).
    frame_seq    the sender's sequence number (u64), echoed in the service's statistics.
    camera_id    the camera's number (u32).
    min_depth_m, max_depth_m   the valid depth range, metres: 0 <= min < max <= 1000 (defaults
                 0 and 10 m, those of `forcefield fuse`).
    joints       the robot's joint positions at the frame's time (radians; metres for a prismatic
                 joint), 1 ... 32 finite values with |q| <= 1000, for a service that filters the
                 robot's own body (`forcefield serve --robot`, which needs all 7 of a Panda).
                 None (the default): no joint state, a version-1 message.

    Returns a bytearray of 160 + 8 * len(joints) + width * height * bytes_per_pixel bytes. Raises TypeError for a
    value of the wrong kind (not an ndarray, a dtype other than uint16 / float32, a
    non-integer sequence number) and ValueError for a wrong shape, memory order or a value outside
    the ranges docs/protocol.md lists, each naming the parameter and the expected form.
    """
    if not isinstance(depth, np.ndarray):
        raise TypeError(f"depth must be a numpy.ndarray of shape (height, width), dtype uint16 or float32, "
                        f"got {type(depth).__name__}")
    if depth.dtype == np.dtype("<u2"):
        encoding = L.ENCODING_16UC1
    elif depth.dtype == np.dtype("<f4"):
        encoding = L.ENCODING_32FC1
    else:
        raise TypeError(f"depth must have dtype uint16 (raw units, 16UC1) or float32 (metres, 32FC1), "
                        f"little-endian; got dtype {depth.dtype.str!r} ({depth.dtype})")
    if depth.ndim != 2:
        raise ValueError(f"depth must have shape (height, width), got shape {depth.shape}")
    if not depth.flags.c_contiguous:
        raise ValueError("depth must be C-contiguous (row-major, no padding between rows); "
                         "pass numpy.ascontiguousarray(depth)")
    height, width = (int(v) for v in depth.shape)
    if not (1 <= width <= L.MAX_FRAME_SIDE_PX and 1 <= height <= L.MAX_FRAME_SIDE_PX
            and width * height <= L.MAX_FRAME_PIXELS):
        raise ValueError(f"depth is {width}x{height} pixels; each side must be 1 ... {L.MAX_FRAME_SIDE_PX} "
                         f"and width * height at most {L.MAX_FRAME_PIXELS} (4096^2)")
    if encoding == L.ENCODING_16UC1:
        if depth_scale is None:
            raise TypeError("depth_scale is required for a uint16 depth image: raw units per metre "
                            "(1000 = millimetres, 5000 = TUM)")
        scale = _real(depth_scale, "depth_scale")
        if not (math.isfinite(scale) and L.MIN_DEPTH_SCALE <= scale <= L.MAX_DEPTH_SCALE):
            raise ValueError(f"depth_scale must be in [1, 1e6] raw units per metre, got {scale!r}")
    else:
        if depth_scale is not None and _real(depth_scale, "depth_scale") != 0.0:
            raise ValueError(f"depth_scale must be None (or 0) for a float32 depth image in metres, got {depth_scale!r}")
        scale = 0.0
    fx, fy, cx, cy = _intrinsics(K, intrinsics, width, height)
    dmin = _real(min_depth_m, "min_depth_m")
    dmax = _real(max_depth_m, "max_depth_m")
    if not (math.isfinite(dmin) and 0 <= dmin <= L.MAX_DEPTH_RANGE_M):
        raise ValueError(f"min_depth_m must be finite and in [0, 1000] metres, got {dmin!r}")
    if not (math.isfinite(dmax) and dmin < dmax <= L.MAX_DEPTH_RANGE_M):
        raise ValueError(f"max_depth_m must be finite and in (min_depth_m, 1000] = ({dmin:g}, 1000] metres, got {dmax!r}")
    t, q = pose_to_tq(T_W_C, "T_W_C", L.MAX_CAMERA_TRANSLATION_M)
    if stamp_ns is None:
        stamp_ns = time.clock_gettime_ns(time.CLOCK_MONOTONIC)
    if isinstance(stamp_ns, bool) or not isinstance(stamp_ns, (numbers.Integral, np.integer)):
        raise TypeError(f"stamp_ns must be an integer (nanoseconds), got {type(stamp_ns).__name__}")
    stamp = int(stamp_ns)
    if not -(1 << 63) <= stamp < (1 << 63):
        raise ValueError(f"stamp_ns must fit a signed 64-bit integer, got {stamp}")
    seq = _uint(frame_seq, "frame_seq", 64)
    cam = _uint(camera_id, "camera_id", 32)

    q_joints = _joints(joints)

    joint_bytes = 8 * len(q_joints)
    message = bytearray(L.FRAME_HEADER_BYTES + joint_bytes + depth.nbytes)
    version = L.FRAME_VERSION_WITH_JOINTS if q_joints else L.FRAME_VERSION
    struct.pack_into(L.FRAME_HEADER_FORMAT, message, 0, L.FRAME_MAGIC, version, L.FRAME_HEADER_BYTES,
                     cam, encoding, seq, stamp, width, height, len(q_joints), 0, scale, fx, fy, cx, cy, dmin, dmax,
                     *t, *q)
    if q_joints:
        struct.pack_into(f"<{len(q_joints)}d", message, L.FRAME_HEADER_BYTES, *q_joints)
    message[L.FRAME_HEADER_BYTES + joint_bytes:] = memoryview(depth).cast("B")
    return message


def _joints(joints):
    """The joint positions as a list of floats (empty for None), checked as the decoder checks them."""
    if joints is None:
        return []
    if isinstance(joints, (str, bytes)) or not hasattr(joints, "__len__"):
        raise TypeError(f"joints must be a sequence of joint positions (radians), got {type(joints).__name__}")
    try:
        q = np.asarray(joints, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError("joints must be a sequence of numbers (radians)") from None
    if q.ndim != 1 or not 1 <= q.size <= L.MAX_FRAME_JOINTS:
        raise ValueError(f"joints must be 1 ... {L.MAX_FRAME_JOINTS} positions in one dimension, got shape {q.shape}")
    for i, v in enumerate(q):
        if not (math.isfinite(v) and abs(v) <= L.MAX_JOINT_ABS):
            raise ValueError(f"joints[{i}] must be finite with |q| <= 1000 (radians or metres), got {float(v)!r}")
    return [float(v) for v in q]


def decode_frame_header(message):
    """Decodes the 160-byte header of a depth-frame message into a dict (no validation).

    For tests and tools: the field names are those of docs/protocol.md; t_W_C and q_W_C are
    tuples, and "joints" the tuple of joint positions that follows the header (empty in version
    1). The pixels are message[160 + 8 * joint_count:].
    """
    values = struct.unpack_from(L.FRAME_HEADER_FORMAT, message, 0)
    names = ["magic", "version", "header_bytes", "camera_id", "encoding", "frame_seq", "stamp_ns", "width",
             "height", "joint_count", "reserved", "depth_scale", "fx", "fy", "cx", "cy", "min_depth_m", "max_depth_m"]
    out = dict(zip(names, values[: len(names)]))
    out["t_W_C"] = tuple(values[len(names): len(names) + 3])
    out["q_W_C"] = tuple(values[len(names) + 3:])
    n = min(out["joint_count"], L.MAX_FRAME_JOINTS)
    out["joints"] = struct.unpack_from(f"<{n}d", message, L.FRAME_HEADER_BYTES) if n else ()
    return out
