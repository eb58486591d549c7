"""Fixtures of the Python module's tests (tests/python_module, CTest label python_module).

Environment (set by tests/CMakeLists.txt): PYTHONPATH = the build tree's python/ folder (the
compiled module), FORCEFIELD_BINARY = the `forcefield` program the module is compared against,
FORCEFIELD_SOURCE_DIR = the repository. Every engine here runs with the Khronos validation layer
on, and every test fails if the layer reported anything during it.
"""

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import forcefield as ff

SOURCE_DIR = Path(os.environ.get("FORCEFIELD_SOURCE_DIR", Path(__file__).resolve().parents[2]))
BINARY = os.environ.get("FORCEFIELD_BINARY", str(SOURCE_DIR / "build" / "host" / "forcefield"))
SCENE_FILE = SOURCE_DIR / "host" / "scenes" / "paper_cylinder.json"

# The test volume: the demo's grid at 96³ (x, y ∈ [−0.6, 0.6] shifted by half a voxel, z from −0.3).
RESOLUTION = 96
VOXEL_SIZE_M = 1.2 / RESOLUTION
MIN_CORNER_M = (-0.6 - 0.5 * VOXEL_SIZE_M, -0.6 - 0.5 * VOXEL_SIZE_M, -0.3)
TRUNCATION_M = 0.15
FRAMES = 6

# The control points of the demo (host/demo/experiment.cpp, paper_control_points) plus one outside
# the volume and one in unobserved space, so every status the CSV can carry is compared.
POINTS_W = np.array(
    [
        [0.15, -0.15, 0.05],
        [0.0, -0.055, 0.05],
        [0.0, -0.0125, 0.115],
        [0.0, -0.025 - 0.015 / np.sqrt(2), 0.10 + 0.015 / np.sqrt(2)],
        [0.0, 0.0, 0.03],  # inside the cylinder
        [2.0, 0.0, 0.0],  # outside the volume
        [0.0, 0.4, 0.6],  # far from every surface
    ]
)


def run_cli(*args, **kwargs):
    """Runs the forcefield program with validation on; fails the test with its output on error."""
    env = dict(os.environ, FORCEFIELD_VALIDATION="1")
    result = subprocess.run([BINARY, *map(str, args)], capture_output=True, text=True, env=env, **kwargs)
    assert result.returncode == 0, f"forcefield {' '.join(map(str, args))}: {result.stdout}\n{result.stderr}"
    return result


@pytest.fixture(scope="session")
def engine():
    return ff.Engine(validation=True)


@pytest.fixture(autouse=True)
def no_validation_messages(engine):
    """Any validation-layer message during a test fails it."""
    engine.clear_validation_messages()
    yield
    assert engine.validation_messages() == []


@pytest.fixture(scope="session")
def dataset_dir(tmp_path_factory):
    """The demo scene rendered by `forcefield render` (D435 noise, 16-bit PNGs): what fuse reads."""
    out = tmp_path_factory.mktemp("render") / "dataset"
    run_cli("render", "--scene", SCENE_FILE, "--out", out, "--max-frames", FRAMES)
    return out


@pytest.fixture(scope="session")
def dataset(dataset_dir):
    return ff.load_dataset(dataset_dir)


def make_volume(engine, merge="exp", storage="float32", **kwargs):
    return ff.Volume(engine, RESOLUTION, VOXEL_SIZE_M, MIN_CORNER_M, TRUNCATION_M, merge=merge, storage=storage,
                     **kwargs)


def fuse_python(engine, dataset, merge="exp", storage="float32", forget_rate=0.0, forget_threshold_mu=0.5,
                forget_came="seen-through", **kwargs):
    volume = make_volume(engine, merge=merge, storage=storage, **kwargs)
    for depth, T_W_C in zip(dataset["depth"], dataset["T_W_C"]):
        volume.integrate(depth, dataset["K"], T_W_C, min_depth_m=dataset["min_depth_m"],
                         max_depth_m=dataset["max_depth_m"], forget_rate=forget_rate,
                         forget_threshold_mu=forget_threshold_mu, forget_came=forget_came)
    return volume


@pytest.fixture(scope="session")
def fused(engine, dataset):
    """The dataset fused from Python with exp merging (n = 3)."""
    return fuse_python(engine, dataset)


def corner_text():
    return ",".join(repr(c) for c in MIN_CORNER_M)
