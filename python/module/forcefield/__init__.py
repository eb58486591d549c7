"""forcefield: projective TSDF fusion on any Vulkan device, and force vectors at control points.

The engine of forcefield (Bien et al., "Generating Force Vectors from Projective Truncated Signed
Distance Fields for Collision Avoidance and Haptic Feedback") in-process, NumPy in and out::

    import forcefield as ff
    engine = ff.Engine()
    v = 1.2 / 256                             # voxel edge, m
    vol = ff.Volume(engine, dims=256, voxel_size_m=v, min_corner_m=(-0.6 - v / 2, -0.6 - v / 2, -0.3),
                    truncation_m=0.15, merge="exp", exp_n=3)
    vol.integrate(depth_m, K, T_W_C)          # (H, W) float32 metres, 3x3 K, 4x4 camera->world
    rows = vol.forces(points_W)               # structured array: x, y, z, fx, fy, fz, d, ...
    force_R, torque_R, rows = vol.wrench(points_W, T_W_R)

Frames: W = world, C = camera (OpenCV: x right, y down, z forward), R = the wrench's reference
frame; T_A_B maps points from B into A. SI units: metres; forces are the paper's inverse-distance
forces in 1/m. The guide is docs/python.md; the signatures are in _forcefield.pyi.
"""

from ._forcefield import (  # noqa: F401
    FORCE_ROW_DTYPE,
    MAX_CONTROL_POINTS,
    MAX_NEIGHBOURHOOD_SIZE,
    STATUS,
    DatasetError,
    DeviceLimitError,
    Engine,
    Error,
    InvalidArgumentError,
    IoError,
    NoSuitableDeviceError,
    Volume,
    WrenchResult,
    default_sigma,
    devices,
    load_dataset,
    render,
    status_names,
)

__version__ = "0.1.0"

__all__ = [
    "FORCE_ROW_DTYPE",
    "MAX_CONTROL_POINTS",
    "MAX_NEIGHBOURHOOD_SIZE",
    "STATUS",
    "DatasetError",
    "DeviceLimitError",
    "Engine",
    "Error",
    "InvalidArgumentError",
    "IoError",
    "NoSuitableDeviceError",
    "Volume",
    "WrenchResult",
    "default_sigma",
    "devices",
    "load_dataset",
    "render",
    "status_names",
]
