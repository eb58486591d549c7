"""Every bad argument raises the exception the docs name, with the parameter in its message, and
changes nothing: the volume's voxels and frame count are the same afterwards."""

import numpy as np
import pytest

import forcefield as ff
from conftest import MIN_CORNER_M, POINTS_W, RESOLUTION, TRUNCATION_M, VOXEL_SIZE_M, make_volume


@pytest.fixture(scope="module")
def frame(dataset):
    return dataset["depth"][0], dataset["K"], dataset["T_W_C"][0]


@pytest.fixture
def volume(engine, frame):
    v = make_volume(engine)
    v.integrate(*frame)
    return v


def snapshot(volume):
    tsdf, weight = volume.read()
    return tsdf.copy(), weight.copy(), volume.frames_integrated


def not_rigid():
    T = np.eye(4)
    T[0, 0] = 2.0
    return T


def fortran(a):
    return np.asfortranarray(a)


# (call on (volume, depth, K, T), exception type, text the message must contain)
INTEGRATE_CASES = {
    "depth float64": (lambda v, d, K, T: v.integrate(d.astype(np.float64), K, T), TypeError, "depth: expected"),
    "depth int32": (lambda v, d, K, T: v.integrate(d.astype(np.int32), K, T), TypeError, "float32 metres"),
    "depth list": (lambda v, d, K, T: v.integrate(d.tolist(), K, T), TypeError, "numpy.ndarray"),
    "depth 3-D": (lambda v, d, K, T: v.integrate(d[None], K, T), ValueError, "(H, W)"),
    "depth strided": (lambda v, d, K, T: v.integrate(d[:, ::2], K, T), ValueError, "C order"),
    "depth Fortran order": (lambda v, d, K, T: v.integrate(fortran(d), K, T), ValueError, "ascontiguousarray"),
    "uint16 without depth_scale": (lambda v, d, K, T: v.integrate((d * 1000).astype(np.uint16), K, T), ValueError,
                                   "depth_scale"),
    "float32 with depth_scale": (lambda v, d, K, T: v.integrate(d, K, T, depth_scale=1000.0), ValueError,
                                 "depth_scale"),
    "depth_scale zero": (lambda v, d, K, T: v.integrate((d * 1000).astype(np.uint16), K, T, depth_scale=0.0),
                         ValueError, "depth_scale"),
    "K shape": (lambda v, d, K, T: v.integrate(d, K[:2], T), ValueError, "K: expected"),
    "K negative focal length": (lambda v, d, K, T: v.integrate(d, (-600.0, 600.0, 320.0, 240.0), T), ValueError,
                                "K:"),
    "K skew": (lambda v, d, K, T: v.integrate(d, K + np.array([[0, 1.0, 0], [0, 0, 0], [0, 0, 0]]), T), ValueError,
               "skew"),
    "K strings": (lambda v, d, K, T: v.integrate(d, ("a", "b", "c", "d"), T), TypeError, "K: expected"),
    "T_W_C shape": (lambda v, d, K, T: v.integrate(d, K, T[:3]), ValueError, "T_W_C: expected a 4x4"),
    "T_W_C not rigid": (lambda v, d, K, T: v.integrate(d, K, not_rigid()), ValueError, "T_W_C:"),
    "T_W_C NaN": (lambda v, d, K, T: v.integrate(d, K, np.full((4, 4), np.nan)), ValueError, "T_W_C"),
    "T_W_C complex": (lambda v, d, K, T: v.integrate(d, K, T.astype(complex)), TypeError, "T_W_C"),
    "depth range empty": (lambda v, d, K, T: v.integrate(d, K, T, min_depth_m=2.0, max_depth_m=1.0), ValueError,
                          "max_depth_m"),
    "min_depth negative": (lambda v, d, K, T: v.integrate(d, K, T, min_depth_m=-1.0), ValueError, "min_depth_m"),
}

FORCE_CASES = {
    "points (N, 2)": (lambda v: v.forces(POINTS_W[:, :2]), ValueError, "points: expected an (N, 3)"),
    "points empty": (lambda v: v.forces(np.zeros((0, 3))), ValueError, "points"),
    "points too many": (lambda v: v.forces(np.zeros((ff.MAX_CONTROL_POINTS + 1, 3))), ValueError,
                        "kMaxControlPoints"),
    "points NaN": (lambda v: v.forces(np.array([[0.0, np.nan, 0.0]])), ValueError, "row 0"),
    "points objects": (lambda v: v.forces(np.array([[None, 1, 2]], dtype=object)), TypeError, "points"),
    "n even": (lambda v: v.forces(POINTS_W, n=4), ValueError, "n: must be odd"),
    "n too large": (lambda v: v.forces(POINTS_W, n=17), ValueError, "n:"),
    "step zero": (lambda v: v.forces(POINTS_W, step=0), ValueError, "step"),
    "sigma negative": (lambda v: v.forces(POINTS_W, sigma=-1.0), ValueError, "sigma"),
    "min_observed above 1": (lambda v: v.forces(POINTS_W, min_observed=1.5), ValueError, "min_observed"),
    "f_max zero": (lambda v: v.forces(POINTS_W, f_max=0.0), ValueError, "f_max"),
    "clamp unknown": (lambda v: v.forces(POINTS_W, clamp="soft"), ValueError, "clamp"),
    "fill unknown": (lambda v: v.forces(POINTS_W, fill="magic"), ValueError, "fill"),
    "distance unknown": (lambda v: v.forces(POINTS_W, distance="cubic"), ValueError, "distance"),
    "backend unknown": (lambda v: v.forces(POINTS_W, backend="cuda"), ValueError, "backend"),
    "wrench T_W_R not rigid": (lambda v: v.wrench(POINTS_W, not_rigid()), ValueError, "T_W_R"),
    "wrench_max negative": (lambda v: v.wrench(POINTS_W, None, -1.0), ValueError, "wrench_max"),
}


def weights_like(v, value=1.0):
    tsdf, weight = v.read((0, 0, 0), (4, 4, 4))
    return tsdf.copy(), np.full_like(weight, value)


WRITE_CASES = {
    "tsdf float64": (lambda v: v.write(*[a.astype(np.float64) for a in weights_like(v)]), TypeError, "tsdf"),
    "tsdf 2-D": (lambda v: v.write(weights_like(v)[0][0], weights_like(v)[1][0]), ValueError, "tsdf"),
    "tsdf Fortran order": (lambda v: v.write(fortran(weights_like(v)[0]), weights_like(v)[1]), ValueError, "C order"),
    "shapes differ": (lambda v: v.write(weights_like(v)[0], weights_like(v)[1][:2]), ValueError, "weight"),
    "negative weight": (lambda v: v.write(*weights_like(v, -1.0)), ValueError, "weight"),
    "tsdf beyond mu": (lambda v: v.write(weights_like(v)[0] + 1.0, weights_like(v)[1]), ValueError, "tsdf"),
    "box outside": (lambda v: v.write(*weights_like(v), origin=(RESOLUTION - 2, 0, 0)), ValueError, ""),
    "origin negative": (lambda v: v.write(*weights_like(v), origin=(-1, 0, 0)), ValueError, "origin"),
    "read box outside": (lambda v: v.read((0, 0, 0), (RESOLUTION + 1, 1, 1)), ValueError, "dims"),
}


@pytest.mark.parametrize("name", sorted(INTEGRATE_CASES))
def test_bad_integrate_raises_and_changes_nothing(volume, frame, name):
    call, exception, text = INTEGRATE_CASES[name]
    before = snapshot(volume)
    with pytest.raises(exception) as info:
        call(volume, *frame)
    assert text in str(info.value)
    after = snapshot(volume)
    assert np.array_equal(before[0], after[0]) and np.array_equal(before[1], after[1]) and before[2] == after[2]


@pytest.mark.parametrize("name", sorted(FORCE_CASES) + sorted(WRITE_CASES))
def test_bad_query_or_write_raises_and_changes_nothing(volume, name):
    call, exception, text = {**FORCE_CASES, **WRITE_CASES}[name]
    before = snapshot(volume)
    with pytest.raises(exception) as info:
        call(volume)
    assert text in str(info.value)
    after = snapshot(volume)
    assert np.array_equal(before[0], after[0]) and np.array_equal(before[1], after[1]) and before[2] == after[2]


def test_invalid_arguments_are_value_errors_and_forcefield_errors(volume):
    with pytest.raises(ff.InvalidArgumentError) as info:
        volume.forces(POINTS_W, n=4)
    assert isinstance(info.value, ValueError) and isinstance(info.value, ff.Error)
    assert info.value.code == "invalid argument"


@pytest.mark.parametrize("kwargs,text", [
    ({"dims": 0}, "dims"),
    ({"dims": (10, 10)}, "dims"),
    ({"voxel_size_m": -0.01}, "voxel_size_m"),
    ({"voxel_size_m": float("nan")}, "voxel_size_m"),
    ({"min_corner_m": (0.0, 0.0)}, "min_corner_m"),
    ({"min_corner_m": (0.0, float("inf"), 0.0)}, "min_corner_m"),
    ({"truncation_m": 0.001}, "truncation_m"),
    ({"merge": "median"}, "merge"),
    ({"exp_n": 0.0, "merge": "exp"}, "exp_n"),
    ({"max_weight": -1.0}, "max_weight"),
    ({"storage": "float16"}, "storage"),
])
def test_bad_volume_arguments_name_the_parameter(engine, kwargs, text):
    args = {"dims": RESOLUTION, "voxel_size_m": VOXEL_SIZE_M, "min_corner_m": MIN_CORNER_M,
            "truncation_m": TRUNCATION_M, **kwargs}
    with pytest.raises(ValueError) as info:
        ff.Volume(engine, **args)
    assert str(info.value).startswith(text), str(info.value)


def test_dims_of_the_wrong_type_is_a_type_error(engine):
    with pytest.raises(TypeError, match="dims"):
        ff.Volume(engine, (1.5, 2.0, 3.0), VOXEL_SIZE_M, MIN_CORNER_M, TRUNCATION_M)


def test_a_volume_over_the_device_limits_is_a_device_limit_error_with_the_numbers(engine):
    with pytest.raises(ff.DeviceLimitError) as info:
        ff.Volume(engine, (100_000, 8, 8), 0.01, (0, 0, 0), 0.1)
    e = info.value
    assert e.unit == "voxels" and e.requested == 100_000 and e.limit_value < 100_000 and e.limit
    # 32 slabs of the device's storage-buffer range: more than a pass can bind (kMaxVolumeSlabs).
    limits = engine.device["limits"]
    slab_bytes = min(limits["max_storage_buffer_range"], limits["max_memory_allocation_size"])
    plane_voxels = 1024 * 1024
    planes = (32 * slab_bytes) // (plane_voxels * 8)
    with pytest.raises(ff.DeviceLimitError) as info:
        ff.Volume(engine, (planes, 1024, 1024), 0.001, (0, 0, 0), 0.01)
    assert info.value.unit == "slabs" and info.value.requested > info.value.limit_value
    assert str(info.value.limit_value) in str(info.value)
    # One x-plane larger than a binding.
    side = int(np.sqrt(limits["max_storage_buffer_range"] / 8)) + 64
    with pytest.raises(ff.DeviceLimitError) as info:
        ff.Volume(engine, (1, side, side), 0.001, (0, 0, 0), 0.01)
    assert info.value.limit == "maxStorageBufferRange" and info.value.unit == "bytes"
    assert info.value.requested == side * side * 8 and info.value.requested > info.value.limit_value


def test_engine_with_an_unknown_device_lists_the_candidates():
    with pytest.raises(ff.NoSuitableDeviceError) as info:
        ff.Engine(device="no-such-device-anywhere")
    assert "no-such-device-anywhere" in str(info.value)
