#!/usr/bin/env python3
"""The fixed costs around fusion, against their floors measured in the same run (issue 14).

usage (from the repository root, with the module built into build/python):
    PYTHONPATH=build/python /usr/bin/python3 benchmarks/bench_fixed_costs.py [--size 512]
        [--repeats 3] [--dir /tmp] [--fuse build/host/forcefield] [--out DIR]

Per repeat, in one process (the Python module over the engine, forcefield.Volume):
  create    Volume(...) of N³ float32 voxels (allocation, first touch of the slabs, pipelines);
  integrate two frames of host/scenes/paper_cylinder.json (for the record; not a fixed cost);
  read      Volume.read() of the whole volume into fresh (tsdf, weight) arrays;
  save      Volume.save(DIR): a read-back, tsdf.npy and weight.npy with CRC-32, volume.json, fsync
            of every file and folder, the rename into place;
and the floors, on the same bytes in the same minutes:
  memcpy    copying the read-back arrays into arrays that exist already (numpy, warm pages) and
            into fresh ones (the first touch included);
  write     the raw bytes of both arrays written to one file in DIR with os.write + os.fsync.
Goal (issue 14): read + save within 3x of memcpy + write; create under 1 s after the first run.
Then, as a user sees it, `forcefield fuse` of the same two frames at N³ end to end (subprocess,
wall time, its output folder on DIR) once per repeat.

Every figure is wall time in seconds; the table gives median [min-max] over the repeats. The
machine's first huge-page allocation can take seconds while the kernel compacts memory
(docs/architecture.md, "Host memory"), which is why the first repeat is reported apart.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent


def log(message):
    print(message, file=sys.stderr, flush=True)


def timed(fn):
    t0 = time.perf_counter()
    result = fn()
    return time.perf_counter() - t0, result


def raw_write(path, arrays):
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        for a in arrays:
            view = memoryview(a).cast("B")
            done = 0
            while done < len(view):
                done += os.write(fd, view[done:done + (64 << 20)])
        os.fsync(fd)
    finally:
        os.close(fd)
    os.unlink(path)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--size", type=int, default=512, help="voxels per edge (default 512: 1 GiB float32)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--dir", type=Path, default=Path(tempfile.gettempdir()), help="where save and write go")
    p.add_argument("--fuse", type=Path, default=REPO / "build" / "host" / "forcefield",
                   help="the forcefield program for the end-to-end fuse (empty: skip)")
    p.add_argument("--out", type=Path, help="write results.json here (a file)")
    args = p.parse_args()
    import forcefield as ff

    n = args.size
    voxel = 1.2 / n
    corner = (-0.6 - voxel / 2, -0.6 - voxel / 2, -0.3)
    scene = ff.render(REPO / "host" / "scenes" / "paper_cylinder.json", max_frames=2)
    work = Path(tempfile.mkdtemp(prefix="ff-fixed-costs-", dir=args.dir))
    dataset = work / "dataset"
    if args.fuse and str(args.fuse):
        subprocess.run([str(args.fuse), "render", "--scene", str(REPO / "host" / "scenes" / "paper_cylinder.json"),
                        "--out", str(dataset), "--max-frames", "2"], check=True, capture_output=True)
    engine = ff.Engine()
    rows = []
    try:
        for r in range(args.repeats):
            row = {"repeat": r + 1}
            row["create_s"], vol = timed(lambda: ff.Volume(engine, n, voxel, corner, 0.15, merge="exp"))
            t0 = time.perf_counter()
            for depth, T in zip(scene["depth"], scene["T_W_C"]):
                vol.integrate(depth, scene["K"], T, min_depth_m=scene["min_depth_m"], max_depth_m=scene["max_depth_m"])
            row["integrate_2_frames_s"] = time.perf_counter() - t0
            row["read_s"], (tsdf, weight) = timed(vol.read)
            row["save_s"], _ = timed(lambda: vol.save(work / "saved"))
            warm_t, warm_w = np.empty_like(tsdf), np.empty_like(weight)
            warm_t[...] = 1.0
            warm_w[...] = 1.0
            row["memcpy_warm_s"], _ = timed(lambda: (np.copyto(warm_t, tsdf), np.copyto(warm_w, weight)))
            row["memcpy_fresh_s"], _ = timed(lambda: (tsdf.copy(), weight.copy()))
            row["write_s"], _ = timed(lambda: raw_write(work / "raw.bin", [tsdf, weight]))
            row["bytes"] = int(tsdf.nbytes + weight.nbytes)
            del vol, tsdf, weight, warm_t, warm_w
            if (work / "saved").exists():
                shutil.rmtree(work / "saved")
            if dataset.exists():
                out = work / "fused"
                t0 = time.perf_counter()
                subprocess.run([str(args.fuse), "fuse", "--dataset", str(dataset), "--out", str(out), "--resolution",
                                str(n), "--min-corner-m", ",".join(repr(c) for c in corner)], check=True,
                               capture_output=True)
                row["fuse_2_frames_end_to_end_s"] = time.perf_counter() - t0
                shutil.rmtree(out)
            floor = row["memcpy_warm_s"] + row["write_s"]
            row["read_plus_save_over_floor"] = (row["read_s"] + row["save_s"]) / floor
            rows.append(row)
            log("repeat %d: %s" % (r + 1, ", ".join(f"{k} {v:.3f}" for k, v in row.items()
                                                  if isinstance(v, float))))
    finally:
        shutil.rmtree(work, ignore_errors=True)

    keys = [k for k in rows[0] if k not in ("repeat", "bytes")]
    print(f"| figure (N = {n}, {rows[0]['bytes'] / 2**30:.2f} GiB read back) | repeat 1 | later repeats: median [min–max] |")
    print("|---|---|---|")
    for k in keys:
        later = sorted(row[k] for row in rows[1:])
        text = (f"{later[len(later) // 2]:.3f} [{later[0]:.3f}–{later[-1]:.3f}]" if later else "–")
        print(f"| {k} | {rows[0][k]:.3f} | {text} |")
    dev = engine.device
    print(f"\nDevice: {dev['name']} ({dev['type']}, {dev['driver_info']}); save/write on {args.dir}; "
          f"{args.repeats} repeats; {time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())}")
    if args.out:
        tmp = args.out.with_name(args.out.name + ".tmp")
        tmp.write_text(json.dumps({"size": n, "device": dev["name"], "rows": rows}, indent=2))
        os.replace(tmp, args.out)


if __name__ == "__main__":
    main()
