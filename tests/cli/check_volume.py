"""Loads a volume written by `forcefield fuse` with NumPy and checks it against volume.json."""
import json
import sys
import zlib

import numpy as np

out = sys.argv[1]
meta = json.load(open(f"{out}/volume.json"))
tsdf = np.load(f"{out}/tsdf.npy")
weight = np.load(f"{out}/weight.npy")
dims = tuple(meta["dims"])
mu = meta["truncation_m"]
assert tsdf.shape == dims and weight.shape == dims, (tsdf.shape, weight.shape, dims)
assert tsdf.dtype == np.float32 and weight.dtype == np.float32
assert np.all(np.abs(tsdf) <= mu * (1 + 1e-6)), "tsdf must be truncated to ±mu"
assert np.all(tsdf[weight == 0] == np.float32(mu)), "unobserved voxels hold mu"
assert np.all(weight >= 0)
observed = (weight > 0).mean()
assert observed > 0.01, f"only {observed:.4f} of the voxels observed"
assert np.any(tsdf[weight > 0] < 0), "some observed voxels must lie behind the surface"
# volume.json ties the files together: each array's size and CRC-32 (zlib.crc32 of the whole file).
assert meta["format"] == "forcefield-volume" and meta["format_version"] == 2, meta.get("format_version")
for name in ("tsdf.npy", "weight.npy"):
    data = open(f"{out}/{name}", "rb").read()
    assert len(data) == meta["arrays"][name]["bytes"], (name, len(data))
    assert zlib.crc32(data) == meta["arrays"][name]["crc32"], name
assert meta["frames"] >= 1 and meta["merge"] in ("average", "minimum", "exp")
print(f"numpy: {out}: shape {tsdf.shape}, {observed:.3f} observed, tsdf in [{tsdf.min():.4f}, {tsdf.max():.4f}] m")
