"""encode_frame refuses what the service would refuse, with the right exception type and a message
naming the parameter and the expected form; transforms round-trip."""

import math

import numpy as np
import pytest

import forcefield_client as ff
from forcefield_client.transforms import pose_to_tq, rotation_from_quaternion

K = (500.0, 500.0, 320.0, 240.0)


def frame(depth=None, **kw):
    args = dict(T_W_C=np.eye(4), intrinsics=(500.0, 500.0, 3.0, 2.0), depth_scale=1000.0, stamp_ns=0)
    args.update(kw)
    return ff.encode_frame(np.zeros((4, 6), np.uint16) if depth is None else depth, **args)


def test_valid_frames_encode():
    assert len(frame()) == 160 + 4 * 6 * 2
    assert len(frame(np.zeros((4, 6), np.float32), depth_scale=None)) == 160 + 4 * 6 * 4
    assert len(frame(np.zeros((4, 6), np.float32), depth_scale=0)) == 160 + 4 * 6 * 4
    # The principal point may lie outside the image within one image size.
    frame(intrinsics=(1.0, 1e6, -6.0, 8.0))
    frame(min_depth_m=0.0, max_depth_m=1000.0)


def test_joints_make_a_version_2_message_with_the_state_before_the_pixels():
    q = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    depth = np.arange(24, dtype=np.uint16).reshape(4, 6)
    m = frame(depth, joints=q)
    assert len(m) == 160 + 8 * 7 + 4 * 6 * 2
    h = ff.decode_frame_header(m)
    assert h["version"] == 2 and h["joint_count"] == 7 and h["reserved"] == 0
    assert h["joints"] == tuple(q)
    assert bytes(m[160 + 56:]) == depth.tobytes()
    # Without joints: version 1, joint_count 0, the message of a version-1 sender.
    h1 = ff.decode_frame_header(frame(depth))
    assert h1["version"] == 1 and h1["joint_count"] == 0 and h1["joints"] == ()
    assert len(frame(joints=np.array(q))) == 160 + 56 + 48  # a NumPy vector works as well


@pytest.mark.parametrize("joints, exc, match", [
    ([], ValueError, r"1 \.\.\. 32 positions"),
    ([0.0] * 33, ValueError, r"1 \.\.\. 32 positions"),
    ([[0.0, 1.0]], ValueError, "one dimension"),
    ([0.0, float("nan")], ValueError, r"joints\[1\] must be finite"),
    ([0.0, 0.0, 1001.0], ValueError, r"joints\[2\]"),
    ("0.1", TypeError, "sequence of joint positions"),
    (0.5, TypeError, "sequence of joint positions"),
    (["a", "b"], TypeError, "sequence of numbers"),
])
def test_bad_joints_are_refused_naming_them(joints, exc, match):
    with pytest.raises(exc, match=match):
        frame(joints=joints)


@pytest.mark.parametrize("depth, match", [
    (np.zeros((4, 6), np.uint8), "dtype uint16 .* or float32"),
    (np.zeros((4, 6), np.float64), "dtype uint16 .* or float32"),
    (np.zeros((4, 6), np.int32), "dtype uint16"),
    (np.zeros((4, 6), ">u2"), "little-endian"),
    ([[0, 1], [2, 3]], "numpy.ndarray"),
])
def test_wrong_dtype_is_a_type_error(depth, match):
    with pytest.raises(TypeError, match=match):
        frame(depth)


@pytest.mark.parametrize("shape", [(24,), (4, 6, 1), (1, 4, 6), ()])
def test_wrong_shape_is_a_value_error(shape):
    with pytest.raises(ValueError, match=r"shape \(height, width\)"):
        frame(np.zeros(shape, np.uint16))


def test_non_contiguous_is_a_value_error():
    base = np.zeros((8, 12), np.uint16)
    for view in (base[::2, ::2], base.T, np.asfortranarray(base[:4, :6])):
        with pytest.raises(ValueError, match="C-contiguous .*ascontiguousarray"):
            frame(view)
    frame(np.ascontiguousarray(base[::2, ::2]))


def _shaped(h, w):
    """A C-contiguous float32 array of shape (h, w) over one element: encode_frame must refuse it
    on its shape, before it reads (or copies) a pixel."""
    base = np.zeros(1, np.float32)
    d = np.lib.stride_tricks.as_strided(base, shape=(h, w), strides=(4 * w, 4), writeable=False)
    assert d.flags.c_contiguous
    return d


@pytest.mark.parametrize("w, h", [(8193, 1), (1, 8193), (4097, 4097), (8192, 2049), (0, 5), (5, 0)])
def test_dimensions(w, h):
    with pytest.raises(ValueError, match="each side must be 1 ... 8192 and width \\* height at most 16777216"):
        frame(_shaped(h, w), depth_scale=None)


@pytest.mark.parametrize("intrinsics, name", [
    ((0.0, 500.0, 3.0, 2.0), "fx"), ((-1.0, 500.0, 3.0, 2.0), "fx"), ((1e-310, 500.0, 3.0, 2.0), "fx"), ((1e6 + 1, 500.0, 3.0, 2.0), "fx"),
    ((math.nan, 500.0, 3.0, 2.0), "fx"), ((500.0, math.inf, 3.0, 2.0), "fy"), ((500.0, 0.0, 3.0, 2.0), "fy"),
    ((500.0, 500.0, -6.5, 2.0), "cx"), ((500.0, 500.0, 12.5, 2.0), "cx"), ((500.0, 500.0, math.nan, 2.0), "cx"),
    ((500.0, 500.0, 3.0, -4.5), "cy"), ((500.0, 500.0, 3.0, 8.5), "cy"),
])
def test_out_of_range_intrinsics_are_value_errors(intrinsics, name):
    with pytest.raises(ValueError, match=rf"^{name} must be finite and in"):
        frame(intrinsics=intrinsics)


def test_intrinsics_forms():
    with pytest.raises(TypeError, match="exactly one of K .* and intrinsics"):
        frame(intrinsics=None)
    with pytest.raises(TypeError, match="exactly one of K"):
        frame(K=np.eye(3))
    with pytest.raises(TypeError, match=r"intrinsics must be a sequence \(fx, fy, cx, cy\)"):
        frame(intrinsics=(1.0, 2.0, 3.0))
    with pytest.raises(TypeError, match=r"intrinsics\[2\] \(cx\) must be a real number"):
        frame(intrinsics=(1.0, 2.0, "3", 1.0))
    with pytest.raises(ValueError, match="K must be a 3x3"):
        frame(intrinsics=None, K=np.eye(4))
    with pytest.raises(ValueError, match="no skew"):
        frame(intrinsics=None, K=[[500, 1, 3], [0, 500, 2], [0, 0, 1]])
    h = ff.decode_frame_header(frame(intrinsics=None, K=[[400, 0, 3], [0, 410, 2], [0, 0, 1]]))
    assert (h["fx"], h["fy"], h["cx"], h["cy"]) == (400, 410, 3, 2)


def test_depth_scale_and_range():
    with pytest.raises(TypeError, match="depth_scale is required for a uint16"):
        frame(depth_scale=None)
    for bad in (0.5, 1e6 * 2, math.nan, 0.0):
        with pytest.raises(ValueError, match=r"depth_scale must be in \[1, 1e6\]"):
            frame(depth_scale=bad)
    with pytest.raises(ValueError, match="depth_scale must be None .* float32"):
        frame(np.zeros((4, 6), np.float32), depth_scale=1000.0)
    with pytest.raises(ValueError, match="min_depth_m"):
        frame(min_depth_m=-0.1)
    with pytest.raises(ValueError, match="max_depth_m"):
        frame(min_depth_m=1.0, max_depth_m=1.0)
    with pytest.raises(ValueError, match="max_depth_m"):
        frame(max_depth_m=1000.5)
    with pytest.raises(TypeError, match="min_depth_m must be a real number"):
        frame(min_depth_m="0")


def test_pose_checks():
    T = np.eye(4)
    T[:3, 3] = (600.0, 600.0, 600.0)
    with pytest.raises(ValueError, match="T_W_C translation .* at most 1000 m"):
        frame(T_W_C=T)
    S = np.diag([2.0, 1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="T_W_C must be a rigid transform"):
        frame(T_W_C=S)
    with pytest.raises(ValueError, match="T_W_C must be a rigid transform"):
        frame(T_W_C=np.diag([-1.0, 1.0, 1.0, 1.0]))  # a reflection
    B = np.eye(4)
    B[3, 0] = 1.0
    with pytest.raises(ValueError, match="last row must be 0 0 0 1"):
        frame(T_W_C=B)
    with pytest.raises(ValueError, match=r"T_W_C must be a 4x4 homogeneous matrix or a pair \(t, q\)"):
        frame(T_W_C=np.eye(3))
    with pytest.raises(ValueError, match="T_W_C must be finite"):
        frame(T_W_C=np.full((4, 4), np.nan))
    with pytest.raises(ValueError, match="unit norm within 0.001"):
        frame(T_W_C=((0, 0, 0), (0, 0, 0, 1.01)))
    with pytest.raises(ValueError, match="quaternion q must be a quaternion"):
        frame(T_W_C=((0, 0, 0), (0, 0, 1)))
    h = ff.decode_frame_header(frame(T_W_C=((1, 2, 3), (0, 0, 0, 1.0005))))
    assert h["t_W_C"] == (1, 2, 3) and h["q_W_C"] == (0, 0, 0, 1.0005)  # as given: the service normalises


def test_integers():
    with pytest.raises(TypeError, match="stamp_ns must be an integer"):
        frame(stamp_ns=1.5)
    with pytest.raises(ValueError, match="frame_seq must be in"):
        frame(frame_seq=-1)
    with pytest.raises(ValueError, match="camera_id must be in"):
        frame(camera_id=2**32)
    assert ff.decode_frame_header(frame(frame_seq=np.uint64(2**64 - 1)))["frame_seq"] == 2**64 - 1


def test_quaternions_round_trip():
    rng = np.random.default_rng(1)
    for _ in range(500):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        R = rotation_from_quaternion(q)
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) > 0
        q2 = ff.quaternion_from_rotation(R)
        assert np.allclose(q2, q if q[3] >= 0 else -q, atol=1e-9)
        T = ff.matrix_from_tq((1, 2, 3), q)
        t, q3 = pose_to_tq(T, "T", 10)
        assert np.allclose(t, (1, 2, 3)) and np.allclose(rotation_from_quaternion(q3), R, atol=1e-12)
    # The four branches of Shepperd's method: rotations of 180 degrees about each axis.
    for axis in range(3):
        q = np.zeros(4)
        q[axis] = 1.0
        assert np.allclose(ff.quaternion_from_rotation(rotation_from_quaternion(q)), q)
