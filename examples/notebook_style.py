#!/usr/bin/env python3
"""The paper's validation experiment (Bien et al., §IV-A) in a few notebook cells, with the in-process
`forcefield` module: render the cylinder scene with D435 noise, fuse it with exp merging (n = 3),
query the forces at the four control points of Fig. 3b and plot a TSDF slice with the force arrows.

    PYTHONPATH=build/python python3 examples/notebook_style.py --resolution 128 --frames 10

Cells are separated by `# %%` (VS Code, Spyder, Jupytext). The demo (`forcefield demo`) runs the
same experiment at 512³ with every merging scheme; docs/validation.md describes it.
"""

# %% Setup: imports, options, paths
import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no display needed; drop this line in a notebook to see the figure inline
import matplotlib.pyplot as plt
import numpy as np

# The repository root: this file is examples/notebook_style.py (in a notebook: run it from the root).
REPO = Path(__file__).resolve().parent.parent if "__file__" in globals() else Path.cwd()
try:
    import forcefield as ff
except ImportError:  # run from a checkout without PYTHONPATH=build/python
    sys.path.insert(0, str(REPO / "build" / "python"))
    import forcefield as ff

def positive_int(text):
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive integer")
    return int(text)


parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
parser.add_argument("--out", type=Path, default=Path("out/notebook_style.png"), help="PNG to write")
parser.add_argument("--resolution", type=positive_int, default=256, metavar="N",
                    help="voxels per edge of the 1.2 m cube (default 256)")
parser.add_argument("--frames", type=positive_int, default=None, metavar="N",
                    help="fuse only N of the 30 views, spread over the whole arc as the demo picks them")
args, _ = parser.parse_known_args()  # known_args: a notebook kernel passes its own arguments

SCENE_FILE = REPO / "host" / "scenes" / "paper_cylinder.json"
EDGE_M = 1.2       # the volume is a 1.2 m cube ...
TRUNCATION_M = 0.15  # ... with mu = 0.15 m, the paper's settings

# %% 1. Render the demo scene: a 5 cm x 10 cm cylinder on a table, seen from an arc of wrist-camera views
with open(SCENE_FILE) as f:
    scene = json.load(f)

t0 = time.perf_counter()
rendered = ff.render(scene, noise=True)  # D435 noise model; depth (N, H, W) metres, 0 = no hit
n_poses = len(rendered["depth"])
n_frames = n_poses if args.frames is None else min(args.frames, n_poses)
# Evenly spread over the trajectory (as `forcefield demo --frames` picks them). render(max_frames=N)
# would instead give the *first* N poses, i.e. only the start of the arc.
frame_index = np.round(np.linspace(0, n_poses - 1, n_frames)).astype(int)
print(f"rendered {n_poses} views of {rendered['width']}x{rendered['height']} ({rendered['noise']} noise) "
      f"in {time.perf_counter() - t0:.1f} s; fusing {n_frames} of them")

# %% 2. Fuse the views into a TSDF volume on the Vulkan device (exp merging, n = 3: the paper's best)
engine = ff.Engine()
voxel_m = EDGE_M / args.resolution
# The demo's corner: x, y in [-0.6, 0.6], z in [-0.3, 0.9], shifted by half a voxel in -x and -y so
# that the planes x = 0 and y = 0 (the cylinder's axis, control points 2-4) pass through voxel centres.
min_corner_m = (-0.6 - 0.5 * voxel_m, -0.6 - 0.5 * voxel_m, -0.3)
vol = ff.Volume(engine, dims=args.resolution, voxel_size_m=voxel_m, min_corner_m=min_corner_m,
                truncation_m=TRUNCATION_M, merge="exp", exp_n=3)
print(f"{vol!r} on {engine.device['name']}")

t0 = time.perf_counter()
for k, f in enumerate(frame_index):
    vol.integrate(rendered["depth"][f], rendered["K"], rendered["T_W_C"][f],
                  min_depth_m=rendered["min_depth_m"], max_depth_m=rendered["max_depth_m"], frame_id=int(f))
    print(f"  frame {k + 1:2d}/{n_frames} (view {f:2d}): {vol.last_integration_host_ms:7.1f} ms", flush=True)
print(f"fused {vol.frames_integrated} frames in {time.perf_counter() - t0:.1f} s")

# %% 3. Forces at the four control points of Fig. 3b (host/demo/experiment.cpp paper_control_points())
diag = 0.015 / np.sqrt(2.0)
points = np.array([
    [0.15, -0.15, 0.05],                # 1: 5 cm above the open table
    [0.0, -0.055, 0.05],                # 2: 3 cm beside the cylinder, at half its height
    [0.0, -0.0125, 0.115],              # 3: 1.5 cm above the top face
    [0.0, -0.025 - diag, 0.10 + diag],  # 4: 1.5 cm from the top rim, 45 deg up and out
])
rows = vol.forces(points, n=3, step=2)  # structured array, one row per point (forcefield.FORCE_ROW_DTYPE)
force = np.stack([rows["fx"], rows["fy"], rows["fz"]], axis=1)  # world frame, 1/m
norm = np.linalg.norm(force, axis=1)

print(f"\n{'#':>2}  {'point [m]':^25}  {'F [1/m]':^26}  {'|F|':>6}  {'d [cm]':>6}  status")
for k, (p, F, n, r) in enumerate(zip(points, force, norm, rows), start=1):
    print(f"{k:>2}  ({p[0]:7.4f}, {p[1]:7.4f}, {p[2]:7.4f})  ({F[0]:7.2f}, {F[1]:7.2f}, {F[2]:7.2f})  "
          f"{n:6.2f}  {100 * r['d']:6.2f}  {ff.status_names(int(r['status']))}")

wrench = vol.wrench(points)  # about the world origin (T_W_R = identity); the mean over the ok points (eq. 16)
print(f"\nwrench about the identity: F = {np.round(wrench.force_R, 3)} 1/m, "
      f"T = {np.round(wrench.torque_R, 4)} (1/m)·m  ({wrench.n_cp} points, scale {wrench.scale:g}, {wrench.backend})")

# %% 4. Plot: the TSDF in the plane x = 0 (through the cylinder's axis) with the forces, and |F| per point
nx, ny, nz = vol.dims
i = int(np.argmin(np.abs(min_corner_m[0] + voxel_m * (np.arange(nx) + 0.5))))  # voxel centre nearest x = 0
# Read back just that slab (vol.tsdf() / vol.weight() would each read the whole volume).
tsdf, weight = vol.read(origin=(i, 0, 0), dims=(1, ny, nz))  # (1, ny, nz): metres (mu where unobserved), weight
plane = np.ma.masked_where(weight[0] == 0, tsdf[0])  # (ny, nz); unobserved voxels masked
extent = (min_corner_m[1], min_corner_m[1] + ny * voxel_m, min_corner_m[2], min_corner_m[2] + nz * voxel_m)

cmap = plt.get_cmap("RdBu_r").copy()  # red = free space, blue = behind the surface, as in docs/figures
cmap.set_bad("0.6")  # grey = never observed
fig, (ax, ax_bar) = plt.subplots(1, 2, figsize=(12, 5.2), gridspec_kw={"width_ratios": [1.3, 1]})
im = ax.imshow(plane.T, origin="lower", extent=extent, cmap=cmap, vmin=-TRUNCATION_M, vmax=TRUNCATION_M,
               interpolation="nearest")
fig.colorbar(im, ax=ax, label="signed distance [m] (clipped at ±μ)")

# Force arrows projected onto the y-z plane: unit vectors drawn 4 cm long (direction only; |F| is on
# the right), so an arrow is shorter where F has an x component.
arrow_m = 0.04
unit = np.divide(force, norm[:, None], out=np.zeros_like(force), where=norm[:, None] > 0)
ax.quiver(points[:, 1], points[:, 2], arrow_m * unit[:, 1], arrow_m * unit[:, 2], angles="xy",
          scale_units="xy", scale=1, color="k", width=0.006)
ax.plot(points[:, 1], points[:, 2], "ko", ms=4)
ax.plot([-0.025, -0.025, 0.025, 0.025], [0.0, 0.10, 0.10, 0.0], "k--", lw=0.8)  # the true cylinder ...
ax.axhline(0.0, color="k", ls="--", lw=0.8)                                      # ... and table top
for k, p in enumerate(points, start=1):
    label = str(k) if p[0] == 0 else f"{k} (x = {p[0]:g})"  # point 1 lies off the plane: projected
    ax.annotate(label, (p[1], p[2]), xytext=(-12, -12), textcoords="offset points", fontweight="bold")
ax.set_xlim(-0.25, 0.15)  # the 0.4 m around the cylinder; drop these two lines for the whole 1.2 m slice
ax.set_ylim(-0.10, 0.30)
ax.set_xlabel("y [m]")
ax.set_ylabel("z [m]")
ax.set_title(f"TSDF at x = {min_corner_m[0] + voxel_m * (i + 0.5):+.4f} m (voxel {i}), "
             f"exp n=3, {args.resolution}³, {n_frames} frames")

bars = ax_bar.bar([str(k) for k in range(1, len(points) + 1)], norm, color="tab:blue")
for b, r in zip(bars, rows):
    ax_bar.annotate(f"d = {100 * r['d']:.1f} cm\n{ff.status_names(int(r['status']))}",
                    (b.get_x() + b.get_width() / 2, b.get_height()), xytext=(0, 3), textcoords="offset points",
                    ha="center", va="bottom", fontsize=8)
ax_bar.set_ylim(0, 1.25 * max(norm.max(), 1e-9))
ax_bar.set_xlabel("control point")
ax_bar.set_ylabel("|F| [1/m]")
ax_bar.set_title("force magnitude per control point (n = 3, step = 2)")
fig.tight_layout()

# %% 5. Save the PNG atomically (a temporary file in the same folder, then rename)
out = args.out
out.parent.mkdir(parents=True, exist_ok=True)
fd, tmp = tempfile.mkstemp(prefix=out.name + ".", suffix=".tmp", dir=out.parent)
try:
    os.fchmod(fd, 0o644)  # mkstemp's 0600 would stay on the final file
    with os.fdopen(fd, "wb") as f:
        fig.savefig(f, format="png", dpi=120)
    os.replace(tmp, out)
except BaseException:
    os.unlink(tmp)
    raise
print(f"wrote {out.resolve()}")
