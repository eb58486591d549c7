"""Cross-check with a peer: Open3D 0.16's UniformTSDFVolume fuses the same rendered dataset that
`forcefield fuse --merge average` fused, with the same geometry, and the two volumes must agree
near the surface.

Conventions mapped (see docs/validation.md):
- pose: our groundtruth.txt holds T_W_C (camera -> world); Open3D's extrinsic is T_C_W = inv(T_W_C).
- depth: 16-bit PNG, depth_scale raw units per metre from camera.json, depth_trunc = max_depth_m.
- truncation: Open3D stores sdf / sdf_trunc clamped to [-1, 1]; we store metres (times mu here).
- voxel centres: both at origin + voxel * (i + 1/2), origin = our min_corner_m, x-major C order.
- signed distance: both along the ray through the pixel (Open3D multiplies depth - z by the pixel's
  depth-to-distance factor; we use the ray through the voxel centre), both average with weight 1.
usage: open3d_crosscheck.py DATASET_DIR OUR_VOLUME_DIR
"""
import json
import sys

import numpy as np
import open3d as o3d

# Named tolerances, in voxels of the volume.
NEAR_SURFACE_VOXELS = 1.0        # compare voxels whose |tsdf| is within one voxel of the surface
MEDIAN_DIFF_TOLERANCE = 0.01     # median |ours - Open3D| in voxels (measured: 4e-5)
P95_DIFF_TOLERANCE = 0.05        # 95th percentile |ours - Open3D| in voxels (measured: 1e-4)
MIN_BOTH_OBSERVED_FRACTION = 0.95  # of our observed near-surface voxels, Open3D must observe this many

dataset, ours_dir = sys.argv[1], sys.argv[2]
meta = json.load(open(f"{ours_dir}/volume.json"))
camera = json.load(open(f"{dataset}/camera.json"))
dims = meta["dims"]
assert dims[0] == dims[1] == dims[2], "the cross-check needs a cubic volume"
assert meta["merge"] == "average", "Open3D only has average merging"
n = dims[0]
voxel = meta["voxel_size_m"]
mu = meta["truncation_m"]
volume = o3d.pipelines.integration.UniformTSDFVolume(
    length=n * voxel, resolution=n, sdf_trunc=mu,
    color_type=o3d.pipelines.integration.TSDFVolumeColorType.NoColor,
    origin=np.array(meta["min_corner_m"], dtype=np.float64).reshape(3, 1))
intrinsic = o3d.camera.PinholeCameraIntrinsic(camera["width"], camera["height"], camera["fx"], camera["fy"],
                                              camera["cx"], camera["cy"])
poses = {}
for line in open(f"{dataset}/groundtruth.txt"):
    if line.startswith("#") or not line.strip():
        continue
    t, tx, ty, tz, qx, qy, qz, qw = map(float, line.split())
    x, y, z, w = qx, qy, qz, qw
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = [tx, ty, tz]
    poses[round(t, 6)] = T
frames = 0
for line in open(f"{dataset}/depth.txt"):
    if line.startswith("#") or not line.strip():
        continue
    t, path = line.split()
    depth = o3d.io.read_image(f"{dataset}/{path}")
    color = o3d.geometry.Image(np.zeros((camera["height"], camera["width"], 3), dtype=np.uint8))
    rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
        color, depth, depth_scale=camera["depth_scale"], depth_trunc=camera.get("max_depth_m", 10.0),
        convert_rgb_to_intensity=False)
    volume.integrate(rgbd, intrinsic, np.linalg.inv(poses[round(float(t), 6)]))
    frames += 1

theirs = np.asarray(volume.extract_volume_tsdf()).reshape(n, n, n, 2)
their_tsdf = theirs[..., 0] * mu
their_weight = theirs[..., 1]
our_tsdf = np.load(f"{ours_dir}/tsdf.npy")
our_weight = np.load(f"{ours_dir}/weight.npy")
near = (our_weight > 0) & (np.abs(our_tsdf) < NEAR_SURFACE_VOXELS * voxel)
both = near & (their_weight > 0)
diff_vox = np.abs(our_tsdf[both] - their_tsdf[both]) / voxel
median, p95 = float(np.median(diff_vox)), float(np.percentile(diff_vox, 95))
observed_fraction = both.sum() / max(near.sum(), 1)
print(f"open3d: {frames} frames, {near.sum()} of our voxels within {NEAR_SURFACE_VOXELS} voxel of the surface, "
      f"{observed_fraction:.3f} also observed by Open3D; |ours - Open3D| median {median:.2e} voxel, "
      f"95th percentile {p95:.2e} voxel, max {float(diff_vox.max()):.2e} voxel, Open3D observed {int((their_weight > 0).sum())} voxels vs our {int((our_weight > 0).sum())} ({voxel * 1e3:.2f} mm voxels)")
ok = (near.sum() > 1000 and observed_fraction >= MIN_BOTH_OBSERVED_FRACTION and median <= MEDIAN_DIFF_TOLERANCE
      and p95 <= P95_DIFF_TOLERANCE)
sys.exit(0 if ok else 1)
