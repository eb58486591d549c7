"""mesh() output that Open3D and matplotlib take as it is, and render() against `forcefield render`."""

import json

import numpy as np
import pytest

import forcefield as ff
from conftest import FRAMES, SCENE_FILE, make_volume

# The cylinder's top face is at z = 0.10 m and its side at r = 0.025 m; a mesh of a 96³ volume
# (12.5 mm voxels) of noisy frames puts the surface within about a voxel of them.
SURFACE_TOLERANCE_M = 0.0125


def test_open3d_takes_the_mesh(fused):
    o3d = pytest.importorskip("open3d")
    vertices, triangles = fused.mesh()
    assert vertices.dtype == np.float64 and vertices.ndim == 2 and vertices.shape[1] == 3
    assert triangles.dtype == np.int32 and triangles.shape[1] == 3 and len(triangles) > 1000
    assert triangles.min() >= 0 and triangles.max() < len(vertices)
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(triangles))
    assert len(mesh.vertices) == len(vertices) and len(mesh.triangles) == len(triangles)
    assert np.array_equal(np.asarray(mesh.vertices), vertices)
    mesh.compute_vertex_normals()
    # The cylinder's top: vertices above the table within the radius lie near z = 0.10 m.
    top = vertices[(np.hypot(vertices[:, 0], vertices[:, 1]) < 0.015) & (vertices[:, 2] > 0.05)]
    assert len(top) > 0
    assert np.median(np.abs(top[:, 2] - 0.10)) < SURFACE_TOLERANCE_M
    # Normals point out of the object (triangles wound counter-clockwise seen from free space):
    # on the top face they point up.
    normals = np.asarray(mesh.vertex_normals)[(np.hypot(vertices[:, 0], vertices[:, 1]) < 0.015)
                                              & (vertices[:, 2] > 0.05)]
    assert np.median(normals[:, 2]) > 0.9


def test_matplotlib_takes_the_mesh(fused):
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    vertices, triangles = fused.mesh()
    figure = plt.figure()
    axes = figure.add_subplot(projection="3d")
    axes.plot_trisurf(vertices[:, 0], vertices[:, 1], vertices[:, 2], triangles=triangles[:2000])
    plt.close(figure)


def test_render_equals_forcefield_render(dataset):
    """forcefield.render of the scene file and of the same scene as a dict give the depth that
    `forcefield render` wrote, up to its 16-bit millimetre PNGs (D435 noise is already on 1 mm)."""
    scene = json.loads(SCENE_FILE.read_text())
    from_dict = ff.render(scene, max_frames=FRAMES)
    from_file = ff.render(SCENE_FILE, max_frames=FRAMES)
    assert from_dict["noise"] == "d435"
    assert np.array_equal(from_dict["depth"], from_file["depth"])
    assert from_dict["depth"].shape == dataset["depth"].shape
    np.testing.assert_allclose(from_dict["T_W_C"], dataset["T_W_C"], atol=1e-6)  # groundtruth.txt decimals
    assert np.array_equal(from_dict["K"], dataset["K"])
    assert np.max(np.abs(from_dict["depth"] - dataset["depth"])) < 0.5e-3 + 1e-6
    clean = ff.render(scene, max_frames=1, noise=False)
    assert clean["noise"] == "none" and not np.array_equal(clean["depth"][0], from_dict["depth"][0])


def test_render_errors_name_the_key():
    scene = json.loads(SCENE_FILE.read_text())
    scene["solids"][1]["radius"] = -1.0
    with pytest.raises(ValueError, match=r"solids\[1\]\.radius"):
        ff.render(scene)
    with pytest.raises(TypeError, match="scene"):
        ff.render(42)
    with pytest.raises(ff.IoError):
        ff.render("/no/such/scene.json")


def test_devices_and_engine_report_the_device(engine):
    devices = ff.devices()
    assert devices and all({"name", "type", "driver", "limits", "suitable", "rejection"} <= set(d) for d in devices)
    assert any(d["suitable"] for d in devices)
    assert engine.device["name"] in [d["name"] for d in devices]
    assert engine.validation_enabled
    assert engine.device["limits"]["max_storage_buffer_range"] > 0


def test_volume_properties(engine, fused):
    assert fused.dims == fused.config["dims"]
    assert fused.last_integration_host_ms > 0
    assert fused.engine.device["name"] == engine.device["name"]
    assert "Volume" in repr(fused)
    v = make_volume(engine)
    assert v.frames_integrated == 0 and v.map_state["frame_id"] == -1
