"""The client's byte layouts against docs/protocol.md itself: the tables are parsed from the doc,
so an offset changed on either side fails here."""

import os
import re
import struct

import numpy as np
import pytest

import forcefield_client as ff
from forcefield_client import _layout as L

_TYPES = {"u8": "B", "u16": "H", "u32": "I", "u64": "Q", "i64": "q", "f64": "d", "f32": "f"}


def _doc(repo_root):
    with open(os.path.join(repo_root, "docs", "protocol.md"), encoding="utf-8") as f:
        return f.read()


def _table_after(text, heading):
    """Rows (cells) of the first markdown table after the line starting with `heading`."""
    start = text.index(heading)
    rows, in_table = [], False
    for line in text[start:].split("\n")[1:]:
        if line.startswith("|"):
            in_table = True
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if set("".join(cells)) <= set("-: "):
                continue  # the separator row
            rows.append(cells)
        elif in_table:
            break
    return rows[1:]  # without the header row


def _field_name(cell):
    return re.match(r"`?(\w+)", cell).group(1)


def _struct_of(doc_type):
    """'3 × f64' -> '<3d'; '4 × u8' -> '4s'; 'u32 (atomic)' -> '<I'."""
    t = doc_type.replace("(atomic)", "").strip()
    parts = [p.strip() for p in t.split("×")]
    count = 1
    for p in parts[:-1]:
        count *= int(p)
    base = parts[-1]
    if base == "u8" and count > 1:
        return f"{count}s"
    return "<" + (str(count) if count > 1 else "") + _TYPES[base]


def test_frame_header_table_matches_the_encoder(repo_root):
    rows = _table_after(_doc(repo_root), "## Depth frame, versions 1 and 2")
    doc_fields = [(int(r[0]), r[1], _field_name(r[2])) for r in rows if r[0].isdigit() and int(r[0]) < 160]
    assert [(o, _struct_of(t), n) for o, t, n in doc_fields] == list(L.FRAME_FIELDS)
    # The joints (version 2) start at 160, the header is exactly that long, and the pixels follow
    # the joints.
    assert any(r[0] == "160" and "joints" in r[2] and r[1] == "joint_count × f64" for r in rows)
    assert any(r[0] == "160 + 8 · joint_count" and "pixels" in r[2] for r in rows)
    assert struct.calcsize(L.FRAME_HEADER_FORMAT) == L.FRAME_HEADER_BYTES == 160


def test_encoded_header_fields_sit_at_the_doc_offsets(repo_root):
    rows = _table_after(_doc(repo_root), "## Depth frame, versions 1 and 2")
    R = ff.matrix_from_tq((0.1, -0.2, 0.3), (0.0, 0.0, np.sin(0.25), np.cos(0.25)))
    depth = (np.arange(6 * 7, dtype=np.uint16).reshape(6, 7) * 100)
    m = ff.encode_frame(depth, T_W_C=R, intrinsics=(525.0, 524.0, 3.5, 2.5), depth_scale=5000.0,
                        stamp_ns=-123456789, frame_seq=2**40 + 3, camera_id=7, min_depth_m=0.1, max_depth_m=4.0)
    q = ff.quaternion_from_rotation(R[:3, :3])
    expected = {
        "magic": b"FFDF", "version": 1, "header_bytes": 160, "camera_id": 7, "encoding": 1,
        "frame_seq": 2**40 + 3, "stamp_ns": -123456789, "width": 7, "height": 6, "joint_count": 0, "reserved": 0,
        "depth_scale": 5000.0, "fx": 525.0, "fy": 524.0, "cx": 3.5, "cy": 2.5, "min_depth_m": 0.1,
        "max_depth_m": 4.0, "t_W_C": (0.1, -0.2, 0.3), "q_W_C": q,
    }
    seen = set()
    for r in rows:
        if not r[0].isdigit() or int(r[0]) >= 160:
            continue
        offset, fmt, name = int(r[0]), _struct_of(r[1]), _field_name(r[2])
        got = struct.unpack_from(fmt, m, offset)
        got = got[0] if len(got) == 1 else got
        want = expected[name]
        if isinstance(want, tuple):
            assert np.allclose(got, want, atol=1e-15), name
        else:
            assert got == want, name
        seen.add(name)
    assert seen == set(expected)
    assert q[3] == pytest.approx(np.cos(0.25)) and q[2] == pytest.approx(np.sin(0.25))
    assert len(m) == 160 + depth.nbytes
    assert bytes(m[160:]) == depth.astype("<u2").tobytes()


def test_float_frames_carry_metres_and_encoding_2():
    depth = np.array([[0.5, np.nan], [1.25, 0.0]], dtype=np.float32)
    m = ff.encode_frame(depth, T_W_C=np.eye(4), K=[[2, 0, 1], [0, 3, 1], [0, 0, 1]], stamp_ns=1)
    h = ff.decode_frame_header(m)
    assert h["encoding"] == ff.ENCODING_32FC1 and h["depth_scale"] == 0.0
    assert (h["fx"], h["fy"], h["cx"], h["cy"]) == (2.0, 3.0, 1.0, 1.0)
    assert np.array_equal(np.frombuffer(bytes(m[160:]), "<f4").reshape(2, 2), depth, equal_nan=True)


def test_segment_header_table(repo_root):
    rows = _table_after(_doc(repo_root), "### Segment header")
    doc = {_field_name(r[2]): (int(r[0]), r[1].replace(" (atomic, a futex word)", "").replace(" (atomic)", ""))
           for r in rows}
    assert doc == {
        "magic": (L.HDR_MAGIC, "4 × u8"), "version": (L.HDR_VERSION, "u16"),
        "header_bytes": (L.HDR_HEADER_BYTES, "u16"), "max_sets": (L.HDR_MAX_SETS, "u32"),
        "max_points": (L.HDR_MAX_POINTS, "u32"), "segment_bytes": (L.HDR_SEGMENT_BYTES, "u64"),
        "set_bytes": (L.HDR_SET_BYTES, "u64"), "sets_offset": (L.HDR_SETS_OFFSET, "u64"),
        "service_pid": (L.HDR_SERVICE_PID, "u32"), "service_state": (L.HDR_SERVICE_STATE, "u32"),
        "heartbeat_ns": (L.HDR_HEARTBEAT_NS, "i64"), "doorbell": (L.HDR_DOORBELL, "u32"),
        "service_sleeping": (L.HDR_SERVICE_SLEEPING, "u32"), "stale_after_ns": (L.HDR_STALE_AFTER_NS, "i64"),
        "reserved": (L.HDR_RESERVED, "184 × u8"),
    }
    meaning = {_field_name(r[2]): r[3] for r in rows}
    assert "`F F R T`" in meaning["magic"] and L.SEGMENT_MAGIC == b"FFRT"
    assert meaning["header_bytes"] == str(L.SEGMENT_HEADER_BYTES)
    assert meaning["max_sets"] == str(L.SEGMENT_DEFAULT_MAX_SETS)
    assert meaning["max_points"].startswith(str(L.SEGMENT_MAX_POINTS))
    assert meaning["set_bytes"] == str(L.SEGMENT_SET_BYTES) and meaning["sets_offset"] == str(L.SEGMENT_SETS_OFFSET)
    assert "131 328" in meaning["segment_bytes"]
    assert 256 + 16 * 8192 == 131328
    assert "0 starting, 1 serving, 2 stopped" in meaning["service_state"]


def test_set_slot_table_and_channels(repo_root):
    text = _doc(repo_root)
    rows = _table_after(text, "### Set slot s")
    doc = {_field_name(r[2]): (int(r[0]), r[1].replace(" (atomic)", "")) for r in rows if r[2] != "reserved"}
    assert doc == {
        "state": (L.SLOT_STATE, "u32"), "point_count": (L.SLOT_POINT_COUNT, "u32"),
        "generation": (L.SLOT_GENERATION, "u32"), "owner_pid": (L.SLOT_OWNER_PID, "u32"),
        "name": (L.SLOT_NAME, "32 × u8"), "t_L_R": (L.SLOT_T_L_R, "3 × f64"),
        "q_L_R": (L.SLOT_Q_L_R, "4 × f64"), "p_L": (L.SLOT_P_L, "64 × 3 × f64"),
    }
    m = re.search(r"Pose channel \(client → service\) at offset (\d+), result channel \(service → client\) at "
                  r"offset (\d+)", text)
    assert (int(m.group(1)), int(m.group(2))) == (L.SLOT_POSE_CHANNEL, L.SLOT_RESULT_CHANNEL)
    assert re.search(r"The bytes from (\d+) to (\d+) are reserved", text).groups() == (
        str(L.SLOT_RESERVED_FROM), str(L.SEGMENT_SET_BYTES))

    ch = _table_after(text, "each a **double-buffered seqlock**")
    assert [r[0] for r in ch] == ["0", "8", "16", "24", "24 + P", "32 + P"]
    assert "published" in ch[0][2] and "slot 0 seq" in ch[2][2] and "slot 1 seq" in ch[4][2]
    for payload in (L.POSE_PAYLOAD_BYTES, L.RESULT_PAYLOAD_BYTES):
        assert L.channel_slot_seq_offset(0, payload) == 16
        assert L.channel_slot_seq_offset(1, payload) == 24 + payload
    assert f"P = {L.POSE_PAYLOAD_BYTES} bytes" in text and f"P = {L.RESULT_PAYLOAD_BYTES} bytes" in text
    assert f"= {L.channel_bytes(L.POSE_PAYLOAD_BYTES)} bytes" in text
    assert f"= {L.channel_bytes(L.RESULT_PAYLOAD_BYTES)} bytes" in text


def test_pose_payload_prose(repo_root):
    text = _doc(repo_root)
    m = re.search(r"Pose payload \(P = 72 bytes\): (.*?)\. The pose", text, re.S)
    fields = re.findall(r"`(\w+)` ((?:\d+ × )?[uif]\d+)", m.group(1))
    offset, layout = 0, []
    for name, doc_type in fields:
        layout.append((name, offset, doc_type))
        offset += struct.calcsize(_struct_of(doc_type))
    dt = L.POSE_PAYLOAD_DTYPE
    assert [(n, o) for n, o, _ in layout] == [(n, dt.fields[n][1]) for n in dt.names]
    assert offset == dt.itemsize == 72


def test_result_payload_table(repo_root):
    rows = _table_after(_doc(repo_root), "Result payload (P = 2672 bytes)")
    dt = L.RESULT_PAYLOAD_DTYPE
    top = [(int(r[0]), _field_name(r[2])) for r in rows if not r[2].startswith("per point")]
    assert top == [(dt.fields[n][1], n) for n in dt.names if n != "points"]
    for r in rows:
        name = _field_name(r[2])
        if name in dt.names:
            assert struct.calcsize(_struct_of(r[1])) == dt.fields[name][0].itemsize, name
    per_point = [r for r in rows if r[2].startswith("per point")][0]
    assert int(per_point[0]) == L.RESULT_POINTS_OFFSET and per_point[1] == "64 × 40 bytes"
    names = re.findall(r"`(\w+)`", per_point[2])
    pt = L.RESULT_POINT_DTYPE
    assert names == list(pt.names) and pt.itemsize == 40
    assert "bit 0 `pose_invalid`" in [r for r in rows if _field_name(r[2]) == "flags"][0][2]
    assert L.RESULT_FLAG_POSE_INVALID == 1 and L.RESULT_FLAG_MAP_CHANGED == 2
