"""The pure-Python readers the example uses: 16-bit PNGs (against files OpenCV wrote, and against
every filter type), TUM-layout folders and control-point CSV files (docs/datasets.md)."""

import json
import os
import struct
import zlib

import numpy as np
import pytest

from forcefield_client.datasets import (DatasetError, associate_timestamps, read_camera_json, read_depth_png,
                                        read_points_csv, read_tum_dataset)

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data")


def opencv_fixture_image():
    """The image tests/python_client/data/opencv_*.png hold (see data/README.md)."""
    w, h = 37, 23
    m = np.zeros((h, w), np.uint16)
    for y in range(h):
        for x in range(w):
            v = 1000 + 37 * x + 11 * y if x < 18 else 60000 - 13 * x * y
            if (x * 7 + y * 3) % 17 == 0:
                v = 0
            if y == 5:
                v = (x * 2654435761) & 0xFFFF
            m[y, x] = v
    return m


@pytest.mark.parametrize("name", ["opencv_default.png", "opencv_level9.png"])
def test_pngs_written_by_opencv(name):
    # opencv_default: OpenCV's default (Sub on every row, as `forcefield render` writes);
    # opencv_level9: libpng's adaptive filters (None, Sub, Up and Paeth rows).
    img = read_depth_png(os.path.join(DATA, name))
    assert img.dtype == np.dtype("<u2") and img.shape == (23, 37)
    assert np.array_equal(img, opencv_fixture_image())


# A PNG writer for the tests, straight from the PNG specification (ISO/IEC 15948, section 9).
def _chunk(kind, body):
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def _paeth(a, b, c):
    p = a + b - c
    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
    return a if pa <= pb and pa <= pc else (b if pb <= pc else c)


def write_png(img, filters, bit_depth=16, colour=0, interlace=0, ihdr=None, extra=b""):
    h, w = img.shape
    data = img.astype(">u2").tobytes() if bit_depth == 16 else img.astype("u1").tobytes()
    bpp = 2 if bit_depth == 16 else 1
    stride = w * bpp
    rows, prev = [], bytes(stride)
    for y in range(h):
        cur = data[y * stride:(y + 1) * stride]
        f = filters[y % len(filters)]
        out = bytearray()
        for i in range(stride):
            a = cur[i - bpp] if i >= bpp else 0
            b = prev[i]
            c = prev[i - bpp] if i >= bpp else 0
            pred = [0, a, b, (a + b) // 2, _paeth(a, b, c)][f]
            out.append((cur[i] - pred) % 256)
        rows.append(bytes([f]) + bytes(out))
        prev = cur
    header = ihdr or struct.pack(">IIBBBBB", w, h, bit_depth, colour, 0, 0, interlace)
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", header) + extra
            + _chunk(b"IDAT", zlib.compress(b"".join(rows))) + _chunk(b"IEND", b""))


@pytest.mark.parametrize("filters", [[0], [1], [2], [3], [4], [0, 1, 2, 3, 4], [4, 3, 2, 1, 0, 3]])
def test_every_filter_type(tmp_path, filters):
    rng = np.random.default_rng(len(filters) * 10 + filters[0])
    img = rng.integers(0, 65536, size=(9, 13), dtype=np.uint16)
    img[2] = np.arange(13) * 5000  # smooth rows, where carries between the two bytes matter
    img[:, 4] = 65535
    p = tmp_path / "d.png"
    p.write_bytes(write_png(img, filters, extra=_chunk(b"tEXt", b"k\0v")))
    assert np.array_equal(read_depth_png(str(p)), img)


def test_refused_pngs(tmp_path):
    img = np.arange(12, dtype=np.uint16).reshape(3, 4)
    good = write_png(img, [1])
    p = tmp_path / "d.png"

    def refused(data, match):
        p.write_bytes(data)
        with pytest.raises(DatasetError, match=match) as e:
            read_depth_png(str(p))
        assert str(p) in str(e.value)

    refused(b"GIF89a" + good[6:], "not a PNG")
    bad_crc = bytearray(good)
    bad_crc[30] ^= 1  # inside IHDR
    refused(bytes(bad_crc), "bad CRC")
    refused(good[:-12], "no IEND")
    refused(good[:40], "truncated")
    refused(write_png(img, [0], bit_depth=8), "bit depth 8")
    refused(write_png(img, [0], ihdr=struct.pack(">IIBBBBB", 4, 3, 16, 2, 0, 0, 0)), "colour type 2")
    refused(write_png(img, [0], ihdr=struct.pack(">IIBBBBB", 4, 3, 16, 0, 0, 0, 1)), "non-interlaced")
    # A header asking for more pixels than a frame may have is refused before decompressing.
    refused(write_png(img, [0], ihdr=struct.pack(">IIBBBBB", 8192, 8192, 16, 0, 0, 0, 0)), "larger than")
    # Image data that does not fit the header's size.
    refused(write_png(img, [0], ihdr=struct.pack(">IIBBBBB", 4, 2, 16, 0, 0, 0, 0)), "image data is")
    refused(write_png(img, [0], ihdr=struct.pack(">IIBBBBB", 5, 3, 16, 0, 0, 0, 0)), "image data is")
    raw = bytearray(b"".join(bytes([0]) + img[y].astype(">u2").tobytes() for y in range(3)))
    raw[9] = 7
    data = (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", struct.pack(">IIBBBBB", 4, 3, 16, 0, 0, 0, 0))
            + _chunk(b"IDAT", zlib.compress(bytes(raw))) + _chunk(b"IEND", b""))
    refused(data, "filter type 7")
    refused(write_png(img, [0], extra=_chunk(b"PLTE", b"\0\0\0")), "critical chunk b'PLTE'")
    with pytest.raises(DatasetError, match="cannot read"):
        read_depth_png(str(tmp_path / "absent.png"))


# -- TUM datasets --------------------------------------------------------------------------------


def make_dataset(root, n=3, camera=None, depth_lines=None, gt_lines=None):
    os.makedirs(root / "depth", exist_ok=True)
    cam = {"width": 4, "height": 3, "fx": 2.0, "fy": 2.0, "cx": 1.5, "cy": 1.0, "depth_scale": 5000,
           "min_depth_m": 0.1, "max_depth_m": 4.0}
    cam.update(camera or {})
    (root / "camera.json").write_text(json.dumps(cam))
    lines, gt = ["# depth", ""], ["# timestamp tx ty tz qx qy qz qw"]
    for i in range(n):
        t = 1.0 + 0.1 * i
        name = f"depth/{t:.6f} frame.png"  # a name with a space
        (root / name).write_bytes(write_png(np.full((3, 4), 1000 * (i + 1), np.uint16), [1]))
        lines.append(f"{t:.6f} {name}")
        gt.append(f"{t + 0.005:.6f} {i * 0.1} 0 0 0 0 0 1")
    (root / "depth.txt").write_text("\n".join(depth_lines or lines) + "\n")
    (root / "groundtruth.txt").write_text("\r\n".join(gt_lines or gt) + "\r\n")
    return root


def test_a_tum_dataset(tmp_path):
    ds = read_tum_dataset(str(make_dataset(tmp_path / "ds")))
    assert ds.camera.depth_scale == 5000 and ds.camera.max_depth_m == 4.0
    assert np.array_equal(ds.camera.K, [[2, 0, 1.5], [0, 2, 1], [0, 0, 1]])
    assert [f.timestamp_s for f in ds.frames] == pytest.approx([1.0, 1.1, 1.2])
    assert [f.T_W_C[0, 3] for f in ds.frames] == pytest.approx([0.0, 0.1, 0.2])
    assert ds.dropped_unassociated == 0
    assert np.all(read_depth_png(ds.frames[2].depth_path) == 3000)


def test_tum_dataset_errors(tmp_path):
    with pytest.raises(DatasetError, match="leads outside the dataset folder"):
        read_tum_dataset(str(make_dataset(tmp_path / "a", depth_lines=["1.0 ../x.png"])))
    with pytest.raises(DatasetError, match="does not exist"):
        read_tum_dataset(str(make_dataset(tmp_path / "b", depth_lines=["1.0 depth/none.png"])))
    with pytest.raises(DatasetError, match=r"groundtruth.txt, line 1: the quaternion's norm"):
        read_tum_dataset(str(make_dataset(tmp_path / "c", gt_lines=["1.0 0 0 0 0 0 0 1.01"])))
    with pytest.raises(DatasetError, match=r"groundtruth.txt, line 2: expected 8 fields"):
        read_tum_dataset(str(make_dataset(tmp_path / "d", gt_lines=["1.0 0 0 0 0 0 0 1", "1.1 0 0 0 0 0 1"])))
    with pytest.raises(DatasetError, match="farther than 1 km"):
        read_tum_dataset(str(make_dataset(tmp_path / "e", gt_lines=["1.0 1001 0 0 0 0 0 1"])))
    with pytest.raises(DatasetError, match="no depth frame has a pose within 20 ms"):
        read_tum_dataset(str(make_dataset(tmp_path / "f", gt_lines=["5.0 0 0 0 0 0 0 1"])))
    with pytest.raises(DatasetError, match="unknown key 'fz'"):
        read_tum_dataset(str(make_dataset(tmp_path / "g", camera={"fz": 1})))
    with pytest.raises(DatasetError, match="width must be an integer"):
        read_tum_dataset(str(make_dataset(tmp_path / "h", camera={"width": 4.0})))
    with pytest.raises(DatasetError, match="more than an image size outside"):
        read_tum_dataset(str(make_dataset(tmp_path / "i", camera={"cx": 9.0})))
    with pytest.raises(DatasetError, match="min_depth_m < max_depth_m"):
        read_tum_dataset(str(make_dataset(tmp_path / "j", camera={"min_depth_m": 4.0})))
    os.remove(tmp_path / "j" / "camera.json")
    with pytest.raises(DatasetError, match="camera.json: cannot read"):
        read_camera_json(str(tmp_path / "j" / "camera.json"))


def test_association_is_greedy_by_time_difference():
    # 1.000 is nearest to 1.009, to which 1.010 is nearer still: 1.010 takes it, 1.000 gets 0.990.
    pairs = associate_timestamps([1.000, 1.010, 2.0], [0.990, 1.009, 1.030])
    assert pairs == [(0, 0), (1, 1)]
    assert associate_timestamps([1.0], [1.02]) == []  # strictly less than 20 ms
    assert associate_timestamps([1.0, 1.0], [1.001]) == [(0, 0)]


# -- control points ------------------------------------------------------------------------------


def test_points_csv(tmp_path):
    p = tmp_path / "p.csv"
    p.write_bytes("\ufeff X , y,Z\r\n# a comment\r\n0,0,0.1\r\n+1.5e-2, -2 ,.5\r\n".encode())
    assert np.array_equal(read_points_csv(str(p)), [[0, 0, 0.1], [0.015, -2, 0.5]])
    for text, match in [("", "no points"), ("x,y,z\n", "no points"), ("1,2\n", "expected 3 fields"),
                        ("1,2,3,4\n", "expected 3 fields"), ("1,2,nan\n", "not a decimal number"),
                        ("1,2,inf\n", "not a decimal number"), ("1,2,3x\n", "not a decimal number"),
                        (",1,2\n", "not a decimal number"), ("1,2,1e999\n", "not finite")]:
        p.write_text(text)
        with pytest.raises(DatasetError, match=match):
            read_points_csv(str(p))
    p.write_text("0,0,0\n" * 65)
    with pytest.raises(DatasetError, match="more than 64 points"):
        read_points_csv(str(p), max_points=64)
