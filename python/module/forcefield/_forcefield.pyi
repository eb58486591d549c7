# Type stub of the compiled module forcefield._forcefield (python/module/src/module.cpp), for
# editors and type checkers. Frames: W = world, C = camera (x right, y down, z forward), R = the
# wrench's reference frame; T_A_B maps points from B into A. Units: metres, pixels for K, forces in
# 1/m (the paper's inverse-distance forces). docs/python.md is the guide.
from os import PathLike
from typing import Any, Iterator, Literal, Sequence, TypedDict, Union, overload

import numpy as np
import numpy.typing as npt

_ArrayLike = npt.ArrayLike
_Path = Union[str, PathLike[str]]
_Merge = Literal["average", "minimum", "exp"]
_Storage = Literal["float32", "compact16"]
_Clamp = Literal["tanh", "hard"]
_Distance = Literal["trilinear", "nearest"]
_Fill = Literal["plane", "nearest", "arrival"]
_Backend = Literal["auto", "device", "host"]
_Inside = Literal["push-out", "as-printed"]
_WrenchMean = Literal["contributing", "all"]
_ExpWeight = Literal["magnitude", "as-printed"]

MAX_CONTROL_POINTS: int
"""Most control points one forces()/wrench() call takes (1024)."""
MAX_NEIGHBOURHOOD_SIZE: int
"""Largest neighbourhood size n (15)."""
STATUS: dict[str, int]
"""The bits of a force row's `status`: ok, outside_volume, insufficiently_observed, inside_object,
zero_gradient, distance_fallback."""

class Error(RuntimeError):
    """Every error of the forcefield engine; `code` names its category."""

    code: str

class InvalidArgumentError(Error, ValueError):
    """A parameter out of its domain; the message starts with the parameter's name."""

class DeviceLimitError(Error):
    """A resource larger than the device allows, refused before anything was allocated."""

    limit: str | None
    """The limit's name, e.g. 'maxStorageBufferRange'."""
    limit_value: int | None
    """The limit, in `unit`."""
    requested: int | None
    """The size asked for, in `unit`."""
    unit: str | None
    """'bytes', 'voxels', 'pixels' or 'slabs'."""

class NoSuitableDeviceError(Error):
    """No Vulkan device passes the requirements; the message lists every candidate and why."""

class DatasetError(Error, ValueError):
    """A dataset or volume folder that is missing or malformed (names the file and line)."""

class IoError(Error, OSError):
    """A file or folder that could not be read or written."""

class DeviceLimits(TypedDict):
    max_storage_buffer_range: int
    max_memory_allocation_size: int
    max_buffer_size: int
    device_local_heap_bytes: int
    max_push_constants_size: int
    max_compute_workgroup_invocations: int
    max_per_stage_storage_buffers: int
    subgroup_size: int
    min_storage_buffer_offset_alignment: int
    max_texel_buffer_elements: int
    timestamps: bool
    timestamp_period_ns: float

class DeviceInfo(TypedDict):
    index: int
    name: str
    type: str
    """'discrete GPU' | 'integrated GPU' | 'virtual GPU' | 'CPU' | 'other'."""
    driver: str
    driver_info: str
    api_version: str
    limits: DeviceLimits
    shader_int64: bool
    second_compute_queue: bool
    suitable: bool
    rejection: str
    """Why the device is not suitable ('' when it is)."""

class VolumeConfig(TypedDict):
    dims: tuple[int, int, int]
    voxel_size_m: float
    min_corner_m: tuple[float, float, float]
    truncation_m: float
    merge: str
    exp_n: float
    max_weight: float
    storage: str
    exp_weight: str
    first_weight_one: bool

class MapState(TypedDict):
    frames: int
    """Frames fused (a loaded volume counts the frames it held)."""
    frame_id: int
    """frame_id of the newest fused frame (-1 where not given)."""
    stamp_ns: int
    """stamp_ns of the newest fused frame (-1 where not given)."""
    camera_id: int
    """camera_id of the newest fused frame (-1 where not given)."""
    generation: int

class _Frames(TypedDict):
    depth: npt.NDArray[np.float32]
    """(N, H, W) depth in metres, 0 = no hit / invalid."""
    T_W_C: npt.NDArray[np.float64]
    """(N, 4, 4) camera-to-world poses."""
    timestamps_s: npt.NDArray[np.float64]
    K: npt.NDArray[np.float64]
    """(3, 3) pinhole matrix, pixels."""
    width: int
    height: int

class RenderedScene(_Frames):
    min_depth_m: float
    max_depth_m: float
    noise: str
    """'d435' or 'none'."""

class Dataset(_Frames):
    depth_scale: float
    min_depth_m: float | None
    max_depth_m: float | None
    dropped_unassociated: int
    warnings: list[str]

FORCE_ROW_DTYPE: np.dtype[Any]
"""The dtype of Volume.forces()'s structured array: x, y, z (m), fx, fy, fz (1/m), d (m),
gx, gy, gz (m/m), observed_fraction (float64), filled, status, observed_count (uint32)."""

def devices(*, validation: bool = False) -> list[DeviceInfo]:
    """Every Vulkan device with its driver, limits and whether it is suitable."""

def status_names(status: int) -> str:
    """A status bit set as names joined by '|' (e.g. 'ok|inside_object'), as `forcefield query` writes it."""

def default_sigma(n: int) -> float:
    """The default kernel sigma for size n: n / 6 samples."""

def render(
    scene: dict[str, Any] | _Path,
    *,
    noise: bool = True,
    max_frames: int | None = None,
    base_dir: _Path | None = None,
) -> RenderedScene:
    """Ray-casts a scene (dict in host/scenes/*.json form, or a file) along its trajectory, with its
    D435 noise model unless noise=False. max_frames keeps the first N poses."""

def load_dataset(dir: _Path, *, max_frames: int | None = None) -> Dataset:
    """Reads a TUM-layout dataset as `forcefield fuse` does."""

class Engine:
    """A Vulkan instance, the chosen device and its queues. Any thread may use it."""

    def __init__(self, device: str | None = None, validation: bool = False) -> None: ...
    @property
    def device(self) -> DeviceInfo: ...
    @property
    def validation_enabled(self) -> bool: ...
    @property
    def separate_query_queue(self) -> bool: ...
    def validation_messages(self) -> list[str]: ...
    def clear_validation_messages(self) -> None: ...

class WrenchResult:
    """Volume.wrench()'s result; unpacks as (force_R, torque_R, points)."""

    force_R: npt.NDArray[np.float64]
    """(3,) F_ext in R's axes, 1/m: the mean of the contributing points' forces (eq. 16), clamped."""
    torque_R: npt.NDArray[np.float64]
    """(3,) T_ext about R's origin, (1/m)·m: the mean of p_i x F_i (eq. 17-18), clamped."""
    points: npt.NDArray[np.void]
    """Per-point results as Volume.forces() returns them."""
    n_cp: int
    scale: float
    map_state: MapState
    backend: str
    def __len__(self) -> int: ...
    def __iter__(self) -> Iterator[Any]: ...
    def __getitem__(self, i: int) -> Any: ...

class Volume:
    """A dense TSDF volume on the engine's device with its integrator; arrays are (nx, ny, nz)."""

    def __init__(
        self,
        engine: Engine,
        dims: int | Sequence[int],
        voxel_size_m: float,
        min_corner_m: _ArrayLike,
        truncation_m: float,
        *,
        merge: _Merge = "average",
        exp_n: float = 3.0,
        max_weight: float = 0.0,
        storage: _Storage = "float32",
        exp_weight: _ExpWeight = "magnitude",
        first_weight_one: bool = False,
    ) -> None: ...
    def integrate(
        self,
        depth: npt.NDArray[np.float32] | npt.NDArray[np.uint16],
        K: _ArrayLike,
        T_W_C: _ArrayLike,
        *,
        depth_scale: float | None = None,
        min_depth_m: float = 0.0,
        max_depth_m: float = 10.0,
        frame_id: int = -1,
        stamp_ns: int = -1,
        camera_id: int = -1,
        forget_rate: float = 0.0,
        forget_threshold_mu: float = 0.5,
        forget_came: str = "seen-through",
    ) -> None:
        """Fuses one (H, W) depth image (float32 m, or uint16 with depth_scale) seen with K at T_W_C;
        forget_rate > 0 forgets for scenes that change, forget_came ('seen-through' | 'always') is
        its "came" rule (docs/merging.md)."""
    def read(
        self, origin: Sequence[int] = (0, 0, 0), dims: Sequence[int] | None = None
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
        """(tsdf m, weight) of a box of voxels."""
    def tsdf(self) -> npt.NDArray[np.float32]: ...
    def weight(self) -> npt.NDArray[np.float32]: ...
    def write(
        self,
        tsdf: npt.NDArray[np.float32],
        weight: npt.NDArray[np.float32],
        origin: Sequence[int] = (0, 0, 0),
    ) -> None: ...
    def reset(self) -> None: ...
    def save(self, dir: _Path) -> None:
        """Writes the `forcefield fuse` output format into dir, atomically."""
    @staticmethod
    def load(engine: Engine, dir: _Path) -> Volume: ...
    def forces(
        self,
        points: _ArrayLike,
        *,
        n: int = 3,
        step: int = 2,
        sigma: float | None = None,
        min_observed: float = 0.5,
        f_max: float = 100.0,
        clamp: _Clamp = "tanh",
        distance: _Distance = "trilinear",
        fill: _Fill = "plane",
        truncated_unobserved: bool = False,
        inside: _Inside = "push-out",
        backend: _Backend = "auto",
    ) -> npt.NDArray[np.void]:
        """Force vectors (eq. 6-15) at (N, 3) control points, world frame, metres."""
    def wrench(
        self,
        points: _ArrayLike,
        T_W_R: _ArrayLike | None = None,
        wrench_max: float = 100.0,
        *,
        n: int = 3,
        step: int = 2,
        sigma: float | None = None,
        min_observed: float = 0.5,
        f_max: float = 100.0,
        clamp: _Clamp = "tanh",
        distance: _Distance = "trilinear",
        fill: _Fill = "plane",
        truncated_unobserved: bool = False,
        inside: _Inside = "push-out",
        wrench_mean: _WrenchMean = "contributing",
        backend: _Backend = "auto",
    ) -> WrenchResult:
        """forces() plus their wrench (eq. 16-18) about R, clamped to wrench_max."""
    def mesh(
        self, *, iso_m: float = 0.0, min_weight: float = 0.0, skip_truncated: bool = False
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int32]]:
        """(vertices (V, 3) world m, triangles (F, 3) int32) of the zero crossing."""
    @property
    def config(self) -> VolumeConfig: ...
    @property
    def dims(self) -> tuple[int, int, int]: ...
    @property
    def frames_integrated(self) -> int: ...
    @property
    def map_state(self) -> MapState: ...
    @property
    def last_integration_gpu_ms(self) -> float: ...
    @property
    def last_integration_host_ms(self) -> float: ...
    @property
    def last_forces_host_ms(self) -> float: ...
    @property
    def last_block_stats(self) -> dict[str, int] | None:
        """skipped, free_space and general 8³ blocks of the last integrate() (None where unavailable)."""
    @property
    def engine(self) -> Engine: ...
