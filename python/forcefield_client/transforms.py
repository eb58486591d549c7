"""Rigid transforms: 4x4 matrices <-> translation + unit quaternion (x, y, z, w, Hamilton).

A transform T_A_B maps coordinates in frame B to frame A: p_A = R_A_B p_B + t_A_B, the convention
of docs/protocol.md (T_W_C: camera to world; T_W_L: link to world; T_L_R: wrench frame R in L).
"""

import math

import numpy as np

from ._layout import QUATERNION_NORM_TOLERANCE

# How far a 4x4 matrix's rotation block may be from orthonormal, per entry of R^T R - I. Poses
# computed in float32 are off by about 1e-7; 1e-5 still refuses a scaled or sheared matrix.
ROTATION_ORTHONORMAL_TOLERANCE = 1e-5


def _as_float_array(value, what, shape, form):
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{what} must be {form} of numbers, got {type(value).__name__}") from None
    if a.shape != shape:
        raise ValueError(f"{what} must be {form} (shape {shape}), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be finite, got {a.tolist()}")
    return a


def quaternion_from_rotation(R):
    """Unit quaternion (x, y, z, w), w >= 0, of the 3x3 rotation matrix R (Shepperd's method)."""
    m = np.asarray(R, dtype=np.float64)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s)
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = (0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s)
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = ((m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = ((m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s)
    q = np.array(q)
    q /= np.linalg.norm(q)
    if q[3] < 0:
        q = -q
    return tuple(float(v) for v in q)


def rotation_from_quaternion(q):
    """3x3 rotation matrix of the quaternion q = (x, y, z, w) (normalised first)."""
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_from_tq(t, q):
    """4x4 homogeneous transform of translation t (3, metres) and quaternion q (x, y, z, w)."""
    T = np.eye(4)
    T[:3, :3] = rotation_from_quaternion(q)
    T[:3, 3] = np.asarray(t, dtype=np.float64)
    return T


def pose_to_tq(pose, what, max_translation_m):
    """Checks a pose and returns it as (t, q): t a tuple of 3 floats (metres), q of 4 (x, y, z, w).

    `pose` is either a 4x4 homogeneous matrix (array-like; its rotation block orthonormal within
    ROTATION_ORTHONORMAL_TOLERANCE with determinant +1, its last row 0 0 0 1) or a pair (t, q) of
    a 3-vector and a quaternion x, y, z, w whose norm is 1 within 1e-3 (passed on as given: the
    service normalises it). Every value must be finite and |t| <= max_translation_m. Raises
    TypeError for something that is not numbers, ValueError naming `what` otherwise.
    """
    if isinstance(pose, (tuple, list)) and len(pose) == 2:
        t = _as_float_array(pose[0], f"{what} translation t", (3,), "a 3-vector (metres)")
        q = _as_float_array(pose[1], f"{what} quaternion q", (4,), "a quaternion (x, y, z, w)")
        norm = float(np.linalg.norm(q))
        if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
            raise ValueError(f"{what} quaternion (x, y, z, w) must have unit norm within "
                             f"{QUATERNION_NORM_TOLERANCE:g}, got norm {norm:.6g}")
        qt = tuple(float(v) for v in q)
    else:
        T = _as_float_array(pose, what, (4, 4), "a 4x4 homogeneous matrix or a pair (t, q)")
        if not np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0]):
            raise ValueError(f"{what} must be a homogeneous transform: its last row must be 0 0 0 1, got {T[3].tolist()}")
        R = T[:3, :3]
        err = float(np.max(np.abs(R.T @ R - np.eye(3))))
        if err > ROTATION_ORTHONORMAL_TOLERANCE or np.linalg.det(R) <= 0:
            raise ValueError(f"{what} must be a rigid transform: its 3x3 block must be a rotation "
                             f"(orthonormal within {ROTATION_ORTHONORMAL_TOLERANCE:g}, determinant +1); "
                             f"max |R^T R - I| = {err:.3g}, det = {np.linalg.det(R):.6g}")
        t = T[:3, 3]
        qt = quaternion_from_rotation(R)
    norm_t = float(np.linalg.norm(t))
    if norm_t > max_translation_m:
        raise ValueError(f"{what} translation is {norm_t:.6g} m from the origin; at most {max_translation_m:g} m")
    return tuple(float(v) for v in t), qt
