"""Reading what `forcefield render` writes, in pure Python: TUM-layout datasets, 16-bit depth
PNGs and control-point CSV files (docs/datasets.md), for examples and tools that stream a
dataset to a service.

Why a PNG reader of our own: neither OpenCV's nor Pillow's Python bindings are part of this
project's dependencies (python3-opencv pulls in the GUI stack; neither is installed by
scripts/install-deps.sh), and the standard library has zlib but no PNG codec. The files to read
are narrow — single-channel 16-bit greyscale, not interlaced, as `forcefield render` (OpenCV's
imwrite) and the TUM benchmark write them — so read_depth_png decodes exactly those, checks
every chunk's CRC and refuses anything else.
"""

import bisect
import json
import math
import os
import re
import struct
import zlib
from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np

from . import _layout as L
from .transforms import matrix_from_tq

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
TUM_MAX_TIME_DIFFERENCE_S = 0.02  # TUM associate.py's default --max_difference, strict <
TUM_MAX_POSE_TRANSLATION_M = 1000.0
MAX_CONTROL_POINTS = 1024  # the force query's limit (kMaxControlPoints)


class DatasetError(ValueError):
    """A dataset file is missing or malformed; the message names the file (and line)."""


# ---------------------------------------------------------------------------------------------
# 16-bit greyscale PNG


def _unfilter(raw, height, width, bpp):
    """Reverses the PNG row filters (None, Sub, Up, Average, Paeth) of `raw` (height rows of
    1 + width * bpp bytes); returns the (height, width * bpp) uint8 image."""
    stride = width * bpp
    rows = np.frombuffer(raw, dtype=np.uint8).reshape(height, 1 + stride)
    out = np.empty((height, stride), dtype=np.uint8)
    prev = np.zeros(stride, dtype=np.uint8)
    for y in range(height):
        kind = int(rows[y, 0])
        line = rows[y, 1:]
        if kind == 0:  # None
            cur = line
        elif kind == 1:  # Sub: cumulative sum, per byte lane, modulo 256
            cur = np.cumsum(line.reshape(width, bpp), axis=0, dtype=np.uint8).reshape(stride)
        elif kind == 2:  # Up
            cur = line + prev
        elif kind in (3, 4):  # Average, Paeth: each byte depends on its left neighbour
            c = line.tolist()
            p = prev.tolist()
            for i in range(stride):
                a = c[i - bpp] if i >= bpp else 0
                b = p[i]
                if kind == 3:
                    c[i] = (c[i] + ((a + b) >> 1)) & 0xFF
                else:
                    d = p[i - bpp] if i >= bpp else 0
                    pa, pb, pc = abs(b - d), abs(a - d), abs(a + b - 2 * d)
                    c[i] = (c[i] + (a if pa <= pb and pa <= pc else (b if pb <= pc else d))) & 0xFF
            cur = np.array(c, dtype=np.uint8)
        else:
            raise ValueError(f"row {y} has PNG filter type {kind} (0 ... 4)")
        out[y] = cur
        prev = out[y]
    return out


def read_depth_png(path, max_pixels=L.MAX_FRAME_PIXELS):
    """Reads a single-channel 16-bit PNG (raw depth units) as a (height, width) uint16 array.

    Only greyscale (colour type 0), bit depth 16, no interlacing; CRCs checked; the size is
    checked from the header (at most max_pixels) before anything is decompressed. Raises
    DatasetError naming the file for anything else.
    """
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        raise DatasetError(f"{path}: cannot read: {e.strerror}") from None

    def fail(why):
        raise DatasetError(f"{path}: {why}")

    if data[:8] != PNG_SIGNATURE:
        fail("not a PNG file (bad signature)")
    pos, header, idat = 8, None, []
    while True:
        if pos + 12 > len(data):
            fail("truncated: no IEND chunk")
        length, kind = struct.unpack_from(">I4s", data, pos)
        end = pos + 8 + length
        if end + 4 > len(data):
            fail(f"truncated in chunk {kind!r}")
        body = data[pos + 8: end]
        (crc,) = struct.unpack_from(">I", data, end)
        if zlib.crc32(kind + body) != crc:
            fail(f"chunk {kind!r} has a bad CRC")
        if header is None and kind != b"IHDR":
            fail("the first chunk is not IHDR")
        if kind == b"IHDR":
            if length != 13 or header is not None:
                fail("bad IHDR chunk")
            header = struct.unpack(">IIBBBBB", body)
            width, height, depth_bits, colour, compression, filtering, interlace = header
            if depth_bits != 16 or colour != 0:
                fail(f"bit depth {depth_bits}, colour type {colour}: a depth PNG is 16-bit greyscale (colour type 0)")
            if compression != 0 or filtering != 0 or interlace != 0:
                fail("only non-interlaced PNGs with the standard compression and filters are read")
            if not (1 <= width <= L.MAX_FRAME_SIDE_PX and 1 <= height <= L.MAX_FRAME_SIDE_PX
                    and width * height <= max_pixels):
                fail(f"{width}x{height} pixels is larger than this reader takes ({max_pixels} pixels)")
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
        elif not (kind[0] & 0x20):  # an unknown critical chunk (upper-case first letter)
            fail(f"unsupported critical chunk {kind!r}")
        pos = end + 4
    width, height = header[0], header[1]
    expected = height * (1 + 2 * width)
    try:
        z = zlib.decompressobj()
        raw = z.decompress(b"".join(idat), expected + 1)
    except zlib.error as e:
        fail(f"corrupt image data: {e}")
    if len(raw) != expected:
        fail(f"image data is {len(raw)} bytes, a {width}x{height} 16-bit image needs {expected}")
    try:
        pixels = _unfilter(raw, height, width, 2)
    except ValueError as e:
        fail(str(e))
    return pixels.view(">u2").reshape(height, width).astype("<u2")


# ---------------------------------------------------------------------------------------------
# TUM layout


@dataclass
class CameraInfo:
    """camera.json of a dataset: pinhole intrinsics in pixels, depth_scale in raw units per metre,
    the optional valid depth range in metres."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    depth_scale: float
    min_depth_m: Optional[float] = None
    max_depth_m: Optional[float] = None

    @property
    def K(self):
        """The 3x3 pinhole matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], pixels."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass
class DatasetFrame:
    """A depth image and the pose associated with it."""

    timestamp_s: float  # the depth frame's timestamp, seconds
    depth_path: str     # the PNG's path
    T_W_C: np.ndarray   # camera -> world, 4x4, metres


@dataclass
class TumDataset:
    """A dataset folder as read_tum_dataset returns it: the camera and the associated frames."""

    dir: str
    camera: CameraInfo
    frames: List[DatasetFrame] = field(default_factory=list)  # sorted by timestamp_s
    dropped_unassociated: int = 0  # depth frames with no pose within 20 ms


def _text_lines(path):
    try:
        with open(path, "r", encoding="utf-8-sig", newline=None) as f:
            text = f.read()
    except OSError as e:
        raise DatasetError(f"{path}: cannot read: {e.strerror}") from None
    except UnicodeDecodeError:
        raise DatasetError(f"{path}: not UTF-8 text") from None
    for number, line in enumerate(text.split("\n"), start=1):
        stripped = line.strip()
        if stripped and not stripped.startswith("#"):
            yield number, stripped


def _finite(text, where):
    try:
        v = float(text)
    except ValueError:
        raise DatasetError(f"{where}: {text!r} is not a number") from None
    if not math.isfinite(v):
        raise DatasetError(f"{where}: {text!r} is not finite")
    return v


def read_camera_json(path):
    """Reads camera.json: width, height (integers), fx, fy, cx, cy, depth_scale and the optional
    min_depth_m, max_depth_m. Unknown keys, wrong types and bad values are DatasetError."""
    try:
        with open(path, "r", encoding="utf-8") as f:
            doc = json.load(f)
    except OSError as e:
        raise DatasetError(f"{path}: cannot read: {e.strerror}") from None
    except ValueError as e:
        raise DatasetError(f"{path}: not JSON: {e}") from None
    if not isinstance(doc, dict):
        raise DatasetError(f"{path}: not a JSON object")
    required = ("width", "height", "fx", "fy", "cx", "cy", "depth_scale")
    optional = ("min_depth_m", "max_depth_m")
    for key in doc:
        if key not in required + optional:
            raise DatasetError(f"{path}: unknown key {key!r}")
    values = {}
    for key in required + optional:
        if key not in doc:
            if key in required:
                raise DatasetError(f"{path}: missing key {key!r}")
            continue
        v = doc[key]
        if key in ("width", "height"):
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= L.MAX_FRAME_SIDE_PX:
                raise DatasetError(f"{path}: {key} must be an integer 1 ... {L.MAX_FRAME_SIDE_PX}, got {v!r}")
        elif isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise DatasetError(f"{path}: {key} must be a finite number, got {v!r}")
        values[key] = v
    cam = CameraInfo(**values)
    if cam.fx <= 0 or cam.fy <= 0:
        raise DatasetError(f"{path}: fx and fy must be > 0")
    if not (-cam.width <= cam.cx <= 2 * cam.width and -cam.height <= cam.cy <= 2 * cam.height):
        raise DatasetError(f"{path}: the principal point ({cam.cx}, {cam.cy}) is more than an image size outside the image")
    if cam.depth_scale <= 0:
        raise DatasetError(f"{path}: depth_scale must be > 0")
    lo = 0.0 if cam.min_depth_m is None else cam.min_depth_m
    if lo < 0 or (cam.max_depth_m is not None and not cam.max_depth_m > lo):
        raise DatasetError(f"{path}: need 0 <= min_depth_m < max_depth_m")
    return cam


def associate_timestamps(first_s, second_s, max_difference_s=TUM_MAX_TIME_DIFFERENCE_S):
    """TUM associate.py: pairs (i, j) with |first_s[i] - second_s[j]| < max_difference_s, taken
    greedily by increasing |dt| (ties by first_s, then second_s), each index at most once; sorted
    by first_s[i]."""
    order = sorted(range(len(second_s)), key=lambda j: second_s[j])
    keys = [second_s[j] for j in order]
    candidates = []
    for i, t in enumerate(first_s):
        lo = bisect.bisect_left(keys, t - max_difference_s)
        hi = bisect.bisect_right(keys, t + max_difference_s)
        for jj in range(lo, hi):
            j = order[jj]
            d = abs(t - second_s[j])
            if d < max_difference_s:
                candidates.append((d, t, second_s[j], i, j))
    candidates.sort()
    used_i, used_j, pairs = set(), set(), []
    for _, _, _, i, j in candidates:
        if i not in used_i and j not in used_j:
            used_i.add(i)
            used_j.add(j)
            pairs.append((i, j))
    pairs.sort(key=lambda p: (first_s[p[0]], p[0]))
    return pairs


_DEPTH_LINE = re.compile(r"([^\s,]+)[\s,]+(.*\S)")


def read_tum_dataset(dir):
    """Reads a TUM-layout dataset folder as `forcefield fuse` does (docs/datasets.md):
    camera.json, depth.txt ("timestamp path", the path the rest of the line, inside `dir`),
    groundtruth.txt ("timestamp tx ty tz qx qy qz qw", camera -> world, metres), associated by
    nearest timestamp within 20 ms. Checks that every listed PNG exists but reads none.
    Raises DatasetError naming the file and line."""
    root = os.path.realpath(dir)
    if not os.path.isdir(root):
        raise DatasetError(f"{dir}: not a folder")
    camera = read_camera_json(os.path.join(dir, "camera.json"))
    depth_txt = os.path.join(dir, "depth.txt")
    depth_stamps, depth_paths = [], []
    for number, line in _text_lines(depth_txt):
        m = _DEPTH_LINE.fullmatch(line)
        where = f"{depth_txt}, line {number}"
        if not m:
            raise DatasetError(f"{where}: expected 'timestamp path'")
        t = _finite(m.group(1), where)
        rel = m.group(2)
        full = os.path.realpath(os.path.join(root, rel))
        if os.path.isabs(rel) or os.path.commonpath([root, full]) != root:
            raise DatasetError(f"{where}: {rel!r} leads outside the dataset folder")
        if not os.path.isfile(full):
            raise DatasetError(f"{where}: {rel!r} does not exist")
        depth_stamps.append(t)
        depth_paths.append(full)
    gt_txt = os.path.join(dir, "groundtruth.txt")
    gt_stamps, gt_poses = [], []
    for number, line in _text_lines(gt_txt):
        where = f"{gt_txt}, line {number}"
        fields = [f for f in re.split(r"[\s,]+", line) if f]
        if len(fields) != 8:
            raise DatasetError(f"{where}: expected 8 fields 'timestamp tx ty tz qx qy qz qw', got {len(fields)}")
        v = [_finite(f, where) for f in fields]
        t, q = np.array(v[1:4]), np.array(v[4:8])
        if abs(np.linalg.norm(q) - 1.0) > L.QUATERNION_NORM_TOLERANCE:
            raise DatasetError(f"{where}: the quaternion's norm {np.linalg.norm(q):.6g} is off 1 by more than 1e-3")
        if np.linalg.norm(t) > TUM_MAX_POSE_TRANSLATION_M:
            raise DatasetError(f"{where}: the translation is farther than 1 km from the origin")
        gt_stamps.append(v[0])
        gt_poses.append(matrix_from_tq(t, q / np.linalg.norm(q)))
    pairs = associate_timestamps(depth_stamps, gt_stamps)
    if not pairs:
        raise DatasetError(f"{dir}: no depth frame has a pose within {TUM_MAX_TIME_DIFFERENCE_S * 1000:g} ms")
    frames = [DatasetFrame(depth_stamps[i], depth_paths[i], gt_poses[j]) for i, j in pairs]
    return TumDataset(dir=dir, camera=camera, frames=frames, dropped_unassociated=len(depth_stamps) - len(pairs))


# ---------------------------------------------------------------------------------------------
# Control points


def read_points_csv(path, max_points=MAX_CONTROL_POINTS):
    """Reads control points, one "x,y,z" per line (metres), as docs/datasets.md specifies: an
    optional header "x,y,z" (any case), '#' comment lines, a UTF-8 byte-order mark and CR LF
    accepted; every data line exactly three finite numbers. Returns an (N, 3) float64 array,
    1 <= N <= max_points; DatasetError naming the file and line otherwise."""
    points = []
    first = True
    for number, line in _text_lines(path):
        where = f"{path}, line {number}"
        fields = [f.strip() for f in line.split(",")]
        if first and [f.lower() for f in fields] == ["x", "y", "z"]:
            first = False
            continue
        first = False
        if len(fields) != 3:
            raise DatasetError(f"{where}: expected 3 fields x,y,z, got {len(fields)}")
        row = []
        for f in fields:
            if not re.fullmatch(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?", f):
                raise DatasetError(f"{where}: {f!r} is not a decimal number")
            row.append(_finite(f, where))
        points.append(row)
        if len(points) > max_points:
            raise DatasetError(f"{path}: more than {max_points} points")
    if not points:
        raise DatasetError(f"{path}: no points")
    return np.array(points, dtype=np.float64)
