#!/usr/bin/env python3
"""Python-module benchmark: the overhead of forcefield's Python calls over the C++ engine, and
forcefield against Open3D's Python TSDF integration, in one run on the same frames.

usage (from the repository root, with the module built into build/python):
    PYTHONPATH=build/python /usr/bin/python3 benchmarks/bench_python.py [--sizes 128,256]
        [--frames 10] [--repeats 3] [--workloads paper,wide] [--out DIR] [--no-open3d]
        [--points 64] [--n 3] [--step 2] [--queries 200]
Progress goes to stderr; a markdown table for docs/bench.md goes to stdout; with --out, DIR gets
results.json (every sample, the settings, the machine) and results.csv (one row per workload and
size: the table's figures as numbers), written atomically (a temporary folder beside DIR, then
renamed into place).

What is measured, per workload and volume size (N³ voxels over a 1.2 m cube, voxel 1.2/N m,
truncation 0.15 m, the workload's min corner). Workloads, their frames rendered in-process by
forcefield.render (640×480, D435 noise): "paper" = host/scenes/paper_cylinder.json (the paper's
table + cylinder, a 30-frame arc; min corner (-0.6, -0.6, -0.3)); "wide" = WIDE_SCENE below (a
table with boxes, spheres and a post seen from 1.1 m out on a full orbit, so that about half the
volume is observed; same min corner); or a scene .json file (same schema, same min corner).

1. Integration overhead of the Python module. For each frame, the wall time of the Python call
   `vol.integrate(depth, K, T_W_C, ...)` (time.perf_counter() around it) is compared with
   `vol.last_integration_host_ms`, the wall time of the C++ ProjectiveIntegrator::integrate call
   measured inside the binding. The difference is what Python adds: pybind11 dispatch, the checks
   and conversions of the arguments (the depth image is copied into a freshly allocated
   DepthImage), the GIL release and re-acquisition and the volume's owner lock. overhead = (python - C++) / C++, per
   frame. The goal (the issue): under 5 % at 256³.
2. Ours against Open3D 0.16 (Debian python3-open3d): `UniformTSDFVolume.integrate` fuses the same
   frames into the same grid (length 1.2 m, resolution N, sdf_trunc 0.15 m, origin = our min
   corner, so the voxel centres coincide; extrinsic = inv(T_W_C); depth_trunc = the scene's
   max_depth_m), as tests/peers/open3d_crosscheck.py does. Ours merges by "average" (no weight
   cap), Open3D's only scheme. Both volumes are fed frame by frame, interleaved, the order
   alternating from frame to frame and from repeat to repeat, so both see the same machine state.
   Open3D's time is its integrate() call alone; building its RGBDImage from the float32 depth is
   timed apart (open3d_prep_ms in results.json) and left out of the ratio, which favours Open3D.
   ratio = Open3D ms / our Python ms, per frame. The goal: >= 2x. On the first repeat (sizes up
   to --check-max-size) the two volumes are compared near the surface, to show they fused the
   same thing (median |ours - Open3D| in voxels).
3. Forces overhead of the Python module. `vol.forces(points, n=, step=)` on the fused volume (the
   engine idle), for P control points and for 1 point, --queries calls each, alternating, paced at
   1 kHz as build/benchmarks/bench_query paces its own (default n=3, step=2: the module's default and
   the paper's). The points are picked once per workload: seeded uniform candidates in a box around
   the objects, kept where the query says `ok` and 2-10 cm from a surface. For each call, its wall
   time (time.perf_counter() around it) is compared with `vol.last_forces_host_ms`, read right after
   it: the wall time of the C++ ForceQuery::compute call measured inside the binding, so the C++
   reference is the same call on the same voxels and points. The difference is what Python adds:
   pybind11 dispatch, the checks and conversion of the points, the GIL release and re-acquisition,
   the volume's locks and building the result's NumPy structured array. overhead = (Python - C++) /
   C++ per call, and the same difference in µs, per call. The 1-point call is almost all fixed
   per-call cost, so its difference in µs is the figure to read for a 1 kHz control loop (a 1 ms
   period); in such a loop each call starts with cold caches, which a larger Python footprint pays
   more for, so back-to-back calls are faster.

Statistics: before anything is timed, a throwaway volume of each kind fuses 3 frames (the
process's first calls are slower still). Then the first frame of every volume (every repeat) is
discarded: it creates the pipelines and touches fresh memory (the figure is kept in
results.json, warmup=true). The warm-up force call of each case (creating the force query) is
discarded too. Medians are over the remaining frames (forces: calls) of all repeats, with [min-max]
over the same samples (p10/p90 in results.json).

Caveats: lavapipe runs "GPU" work on the same CPU cores as Python and Open3D, so any other load
on the machine moves every figure; timings on a shared machine are noisy, so read small
differences as noise. Open3D parallelises with OpenMP and lavapipe with its own threads, each by
default over every core (OMP_NUM_THREADS and LP_NUM_THREADS are recorded; set them to pin both).
Python's garbage collector is off during the timed loops. A single frame's overhead can jump by
milliseconds when another process takes the core between the Python and C++ timers; the median
is the figure to read. Open3D's UniformTSDFVolume takes about 48 bytes per
voxel (6 GiB at 512³): sizes whose Open3D volume would not fit the available memory are run
without it. 512³ works on lavapipe but is slow; the default size is 256 only.
"""

import argparse
import csv
import datetime
import gc
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
EDGE_M = 1.2                 # volume edge, metres, at every size
TRUNCATION_M = 0.15          # mu, metres
OPEN3D_BYTES_PER_VOXEL = 48  # UniformTSDFVolume 0.16 (TSDFVoxel with its colour), measured
POINT_SEED = 11
NEAR_SURFACE_M = (0.02, 0.10)  # control points are kept at this distance from a surface
LOOP_PERIOD_S = 1e-3           # forces calls paced at 1 kHz, like bench_query


# The second workload: a table with boxes, spheres and a post, seen from farther back on a full
# orbit, so that much of the volume is in view (host/scene/scene_json.h schema).
WIDE_SCENE = {
    "solids": [
        {"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]},
        {"type": "box", "center": [0.22, 0.15, 0.10], "size": [0.20, 0.15, 0.20], "rpy_deg": [0, 0, 20]},
        {"type": "box", "center": [-0.25, 0.22, 0.06], "size": [0.30, 0.12, 0.12], "rpy_deg": [0, 0, -35]},
        {"type": "box", "center": [0.05, -0.35, 0.04], "size": [0.16, 0.16, 0.08]},
        {"type": "sphere", "center": [-0.12, -0.22, 0.12], "radius": 0.12},
        {"type": "sphere", "center": [0.32, -0.18, 0.07], "radius": 0.07},
        {"type": "cylinder", "base_center": [0, 0, 0], "axis": [0, 0, 1], "radius": 0.04, "height": 0.30},
    ],
    "camera": {"width": 640, "height": 480, "fx": 615, "fy": 615, "cx": 319.5, "cy": 239.5,
               "min_depth_m": 0.1, "max_depth_m": 3.0},
    "trajectory": {"type": "orbit", "center": [0, 0, 0.1], "radius_m": 1.1, "height_m": 0.7,
                   "start_deg": 0, "end_deg": 348, "frames": 30},
    "noise": {"model": "d435", "subpixel": 0.08, "baseline_m": 0.05, "seed": 1,
              "quantisation_m": 0.001, "left_band": True, "shadows": True},
}

# Workloads: the scene, the volume's min corner (the 1.2 m cube must hold the scene) and the box
# the control points are drawn from. A --workloads entry ending in .json is a scene file of the
# same schema, run with the paper's min corner and points drawn from the whole volume.
PAPER_MIN_CORNER_M = (-0.6, -0.6, -0.3)
WORKLOADS = {
    "paper": {
        "scene": str(REPO / "host" / "scenes" / "paper_cylinder.json"),
        "min_corner_m": PAPER_MIN_CORNER_M,
        "point_box_m": ((-0.12, -0.12, 0.02), (0.12, 0.12, 0.16)),
        "about": "host/scenes/paper_cylinder.json: table + 5 cm x 10 cm cylinder, orbit radius 0.45 m, 0.30 m up",
    },
    "wide": {
        "scene": WIDE_SCENE,
        "min_corner_m": PAPER_MIN_CORNER_M,
        "point_box_m": ((-0.5, -0.5, 0.02), (0.5, 0.5, 0.40)),
        "about": "table + 3 boxes, 2 spheres, a 30 cm post; full orbit radius 1.1 m, 0.7 m up "
                 "(this script's WIDE_SCENE)",
    },
}

T_START = time.perf_counter()


def log(message):
    print(f"[{time.perf_counter() - T_START:7.1f} s] {message}", file=sys.stderr, flush=True)


def import_forcefield():
    """The compiled module: from PYTHONPATH, else from this checkout's build/python."""
    try:
        import forcefield
    except ImportError:
        sys.path.insert(0, str(REPO / "build" / "python"))
        try:
            import forcefield
        except ImportError as e:
            sys.exit(f"bench_python: cannot import forcefield ({e}); run with PYTHONPATH=build/python")
    return forcefield


# ---------------------------------------------------------------------------------------------
# Statistics and formatting.

def stats(values):
    """median, min, max, p10, p90, mean and count of a list of numbers (None when empty)."""
    a = np.asarray([v for v in values if v is not None], dtype=np.float64)
    if a.size == 0:
        return None
    return {"n": int(a.size), "median": float(np.median(a)), "min": float(a.min()), "max": float(a.max()),
            "p10": float(np.percentile(a, 10)), "p90": float(np.percentile(a, 90)), "mean": float(a.mean())}


def fmt_num(v, digits=None):
    if v is None:
        return "—"
    if digits is None:
        mag = abs(v)
        digits = 0 if mag >= 100 else 1 if mag >= 10 else 2 if mag >= 1 else 3
    text = f"{v:.{digits}f}"
    return text.replace("-", "−")  # a real minus: "−3.0–5.0" stays readable as a range


def cell(s, scale=1.0, digits=None, suffix=""):
    """'median [min–max]' of a stats() dict."""
    if s is None:
        return "—"
    return (f"{fmt_num(s['median'] * scale, digits)}{suffix} "
            f"[{fmt_num(s['min'] * scale, digits)}–{fmt_num(s['max'] * scale, digits)}]")


# ---------------------------------------------------------------------------------------------
# The machine.

def read_meminfo(key):
    try:
        for line in open("/proc/meminfo"):
            if line.startswith(key + ":"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def machine_info():
    cpu = platform.processor() or ""
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    git = None
    try:
        git = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=10).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        pass
    return {
        "date_utc": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "cpu": cpu,
        "logical_cpus": os.cpu_count(),
        "cpus_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "memory_total_bytes": read_meminfo("MemTotal"),
        "load_average_start": os.getloadavg()[0],
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "git": git,
        "env": {k: os.environ.get(k)
                for k in ("OMP_NUM_THREADS", "OMP_WAIT_POLICY", "LP_NUM_THREADS", "FORCEFIELD_DEVICE")},
        "command": " ".join([Path(sys.executable).name] + sys.argv),
    }


# ---------------------------------------------------------------------------------------------
# Workloads and frames.

def resolve_workload(name):
    if name in WORKLOADS:
        return dict(WORKLOADS[name], name=name)
    if name.endswith(".json"):
        path = Path(name).resolve()
        lo = np.array(PAPER_MIN_CORNER_M) + 0.05
        return {"name": path.stem, "scene": str(path), "min_corner_m": PAPER_MIN_CORNER_M,
                "point_box_m": (tuple(lo), tuple(lo + EDGE_M - 0.1)), "about": f"scene file {path}"}
    sys.exit(f"bench_python: --workloads: unknown workload '{name}' (known: {', '.join(WORKLOADS)}, "
             "or a .json scene file)")


def render_frames(ff, workload, frames):
    t0 = time.perf_counter()
    r = ff.render(workload["scene"], max_frames=frames)
    depth = np.ascontiguousarray(r["depth"], dtype=np.float32)
    got = depth.shape[0]
    log(f"{workload['name']}: rendered {got} frames {r['width']}x{r['height']} (noise {r['noise']}) in "
        f"{time.perf_counter() - t0:.1f} s; valid pixels {float((depth > 0).mean()) * 100:.1f} %")
    if got < frames:
        log(f"{workload['name']}: the trajectory has only {got} frames (asked for {frames})")
    if got < 2:
        sys.exit(f"bench_python: {workload['name']}: need at least 2 frames (the first is warm-up)")
    return {"depth": depth, "T_W_C": np.asarray(r["T_W_C"], dtype=np.float64), "K": np.asarray(r["K"]),
            "width": int(r["width"]), "height": int(r["height"]), "min_depth_m": float(r["min_depth_m"]),
            "max_depth_m": float(r["max_depth_m"]), "noise": r["noise"],
            "valid_fraction": float((depth > 0).mean())}


# ---------------------------------------------------------------------------------------------
# Open3D.

class Open3DPeer:
    """Open3D 0.16's legacy UniformTSDFVolume on the same grid, fed float32 depth in metres."""

    def __init__(self, o3d, frames):
        self.o3d = o3d
        K = frames["K"]
        self.intrinsic = o3d.camera.PinholeCameraIntrinsic(frames["width"], frames["height"], K[0, 0], K[1, 1],
                                                           K[0, 2], K[1, 2])
        self.extrinsics = [np.linalg.inv(T) for T in frames["T_W_C"]]  # Open3D wants T_C_W
        # NoColor ignores the colour, but an RGBDImage needs one of the depth's size.
        self.color = o3d.geometry.Image(np.zeros((frames["height"], frames["width"], 3), dtype=np.uint8))
        self.depth_trunc = frames["max_depth_m"]
        self.volume = None

    def new_volume(self, size, min_corner_m):
        integration = self.o3d.pipelines.integration
        self.volume = integration.UniformTSDFVolume(
            length=EDGE_M, resolution=size, sdf_trunc=TRUNCATION_M,
            color_type=integration.TSDFVolumeColorType.NoColor,
            origin=np.asarray(min_corner_m, dtype=np.float64).reshape(3, 1))

    def integrate(self, depth, f):
        """(prep ms, integrate ms): building the RGBDImage, then the integrate() call."""
        o3d = self.o3d
        t0 = time.perf_counter()
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            self.color, o3d.geometry.Image(depth), depth_scale=1.0, depth_trunc=self.depth_trunc,
            convert_rgb_to_intensity=False)
        t1 = time.perf_counter()
        self.volume.integrate(rgbd, self.intrinsic, self.extrinsics[f])
        t2 = time.perf_counter()
        return (t1 - t0) * 1e3, (t2 - t1) * 1e3

    def compare(self, vol, size):
        """Near-surface agreement with our volume, as tests/peers/open3d_crosscheck.py measures it."""
        voxel = EDGE_M / size
        theirs = np.asarray(self.volume.extract_volume_tsdf()).reshape(size, size, size, 2)
        their_tsdf = theirs[..., 0] * TRUNCATION_M  # Open3D stores sdf / sdf_trunc
        their_weight = theirs[..., 1]
        our_tsdf, our_weight = vol.read()
        near = (our_weight > 0) & (np.abs(our_tsdf) < voxel)
        both = near & (their_weight > 0)
        diff = np.abs(our_tsdf[both] - their_tsdf[both]) / voxel
        return {"near_surface_voxels": int(near.sum()),
                "also_observed_by_open3d": float(both.sum() / max(int(near.sum()), 1)),
                "median_abs_diff_voxels": float(np.median(diff)) if diff.size else None,
                "p95_abs_diff_voxels": float(np.percentile(diff, 95)) if diff.size else None,
                "our_observed_fraction": float((our_weight > 0).mean()),
                "open3d_observed_fraction": float((their_weight > 0).mean())}


def open3d_fits(size):
    """Whether Open3D's volume (and ours, in host memory on a CPU device) fits the free memory."""
    available = read_meminfo("MemAvailable")
    need = (OPEN3D_BYTES_PER_VOXEL + 8) * size ** 3
    return available is None or need < 0.8 * available, need, available


# ---------------------------------------------------------------------------------------------
# Forces.

def sleep_until(t):
    dt = t - time.perf_counter()
    if dt > 0:
        time.sleep(dt)


def pick_points(ff, vol, box, count, n, step, backend, seed):
    """`count` control points in `box`, kept where the query says ok and 2–10 cm from a surface,
    from seeded uniform candidates (topped up with the nearest-to-5-cm others when too few)."""
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(box[0], dtype=np.float64), np.asarray(box[1], dtype=np.float64)
    near, rest = [], []
    for _ in range(8):
        cand = lo + (hi - lo) * rng.random((ff.MAX_CONTROL_POINTS, 3))
        rows = vol.forces(cand, n=n, step=step, backend=backend)
        ok = ((rows["status"] & ff.STATUS["ok"]) != 0) & ((rows["status"] & ff.STATUS["inside_object"]) == 0)
        keep = ok & (rows["d"] >= NEAR_SURFACE_M[0]) & (rows["d"] <= NEAR_SURFACE_M[1])
        near.extend(cand[keep])
        rest.extend(zip(np.abs(rows["d"][~keep] - 0.05), map(tuple, cand[~keep])))
        if len(near) >= count:
            break
    points = list(near[:count])
    if len(points) < count:
        rest.sort(key=lambda x: x[0])
        points += [np.array(p) for _, p in rest[:count - len(points)]]
    return np.asarray(points, dtype=np.float64), min(len(near), count)


def time_forces(vol, many, one, n, step, backend, queries):
    """Per call, for the P points and for 1 point (alternating, paced at 1 kHz): the Python call's
    wall time and the C++ ForceQuery::compute time the binding measured in it (ms), as
    {"python_ms": [...], "cpp_ms": [...]} each; the first call of each (it creates the force
    query) is discarded."""
    vol.forces(many, n=n, step=step, backend=backend)
    vol.forces(one, n=n, step=step, backend=backend)
    out_many, out_one = {"python_ms": [], "cpp_ms": []}, {"python_ms": [], "cpp_ms": []}
    next_t = time.perf_counter()
    for _ in range(queries):
        for points, out in ((many, out_many), (one, out_one)):
            sleep_until(next_t)
            t0 = time.perf_counter()
            vol.forces(points, n=n, step=step, backend=backend)
            t1 = time.perf_counter()
            out["cpp_ms"].append(vol.last_forces_host_ms)  # this call's, read before anything else runs
            out["python_ms"].append((t1 - t0) * 1e3)
            next_t += LOOP_PERIOD_S
            if next_t < t1:
                next_t = t1  # a late call does not make the next ones burst (as bench_query)
    return out_many, out_one


# ---------------------------------------------------------------------------------------------
# One volume: integration (ours and Open3D interleaved), the agreement check and the forces.

def integrate_ours(vol, depth, frames, f):
    """Our Python call's wall time and the C++ call's, as measured inside the binding (ms)."""
    K, T_W_C = frames["K"], frames["T_W_C"][f]
    lo, hi = frames["min_depth_m"], frames["max_depth_m"]
    t0 = time.perf_counter()
    vol.integrate(depth, K, T_W_C, min_depth_m=lo, max_depth_m=hi, frame_id=f)
    t1 = time.perf_counter()
    gpu = vol.last_integration_gpu_ms
    return {"ours_python_ms": (t1 - t0) * 1e3, "ours_cpp_ms": vol.last_integration_host_ms,
            "ours_gpu_ms": gpu if gpu >= 0 else None}


def warm_up(ctx, workload, frames, size):
    """A throwaway volume of each kind fed a few frames before anything is timed: the process's
    first calls (OpenMP's thread pool, the allocator's thresholds, first shader compiles) are slower
    than the first frame of a later volume."""
    ff = ctx["ff"]
    t0 = time.perf_counter()
    vol = ff.Volume(ctx["engine"], size, EDGE_M / size, workload["min_corner_m"], TRUNCATION_M, merge="average")
    peer = ctx["peers"].get(workload["name"])
    if peer is not None:
        peer.new_volume(size, workload["min_corner_m"])
    for f in range(min(3, frames["depth"].shape[0])):
        integrate_ours(vol, frames["depth"][f], frames, f)
        if peer is not None:
            peer.integrate(frames["depth"][f], f)
    if peer is not None:
        peer.volume = None
    log(f"warm-up: {workload['name']} {size}³, 3 frames, not timed ({time.perf_counter() - t0:.1f} s)")


def run_case(ctx, repeat, workload, frames, size):
    ff, args = ctx["ff"], ctx["args"]
    name = workload["name"]
    voxel = EDGE_M / size
    label = f"repeat {repeat + 1}/{args.repeats} {name} {size}³"
    try:
        vol = ff.Volume(ctx["engine"], size, voxel, workload["min_corner_m"], TRUNCATION_M, merge="average")
    except ff.DeviceLimitError as e:
        ctx["skipped"].append({"workload": name, "size": size, "repeat": repeat, "why": str(e)})
        log(f"{label}: skipped: {e}")
        return
    peer = None
    if ctx["o3d"] is not None:
        fits, need, available = open3d_fits(size)
        if fits:
            peer = ctx["peers"][name]
            peer.new_volume(size, workload["min_corner_m"])
        elif repeat == 0:
            why = (f"Open3D's volume and ours need ~{need / 2**30:.1f} GiB, "
                   f"{(available or 0) / 2**30:.1f} GiB available")
            ctx["skipped"].append({"workload": name, "size": size, "what": "open3d", "why": why})
            log(f"{label}: Open3D left out: {why}")

    count = frames["depth"].shape[0]
    gc.collect()
    gc.disable()
    try:
        for f in range(count):
            depth = frames["depth"][f]
            ours_first = (f + repeat) % 2 == 0
            rec = {"workload": name, "size": size, "repeat": repeat, "frame": f, "warmup": f == 0,
                   "order": "ours_first" if ours_first else "open3d_first"}

            for who in (("ours", "open3d") if ours_first else ("open3d", "ours")):
                if who == "ours":
                    rec.update(integrate_ours(vol, depth, frames, f))
                elif peer is not None:
                    rec["open3d_prep_ms"], rec["open3d_ms"] = peer.integrate(depth, f)
            rec["overhead_ms"] = rec["ours_python_ms"] - rec["ours_cpp_ms"]
            rec["overhead"] = rec["overhead_ms"] / rec["ours_cpp_ms"]
            rec["ratio"] = rec["open3d_ms"] / rec["ours_python_ms"] if peer is not None else None
            ctx["integration"].append(rec)
            line = (f"{label} frame {f + 1}/{count}{' (warm-up, discarded)' if f == 0 else ''}: ours "
                    f"{rec['ours_python_ms']:.2f} ms (C++ {rec['ours_cpp_ms']:.2f} ms, "
                    f"+{rec['overhead'] * 100:.1f} %)")
            if peer is not None:
                line += f", Open3D {rec['open3d_ms']:.2f} ms ({rec['ratio']:.2f}x)"
            log(line)
    finally:
        gc.enable()

    if peer is not None and repeat == 0 and size <= args.check_max_size:
        check = peer.compare(vol, size)
        check.update(workload=name, size=size)
        ctx["checks"].append(check)
        log(f"{label}: vs Open3D: median |Δ| {check['median_abs_diff_voxels']:.2e} voxel over "
            f"{check['near_surface_voxels']} near-surface voxels ({check['also_observed_by_open3d'] * 100:.1f} % "
            f"also observed by Open3D); observed: ours {check['our_observed_fraction'] * 100:.1f} %, "
            f"Open3D {check['open3d_observed_fraction'] * 100:.1f} % of the volume")

    if args.queries > 0:
        if ctx["backend"] is None:
            ctx["backend"] = vol.wrench(np.array([[0.0, 0.0, 0.1]]), n=args.n, step=args.step,
                                        backend=args.backend).backend
            log(f"forces: backend '{args.backend}' runs on '{ctx['backend']}'")
        if name not in ctx["points"]:
            points, near = pick_points(ff, vol, workload["point_box_m"], args.points, args.n, args.step,
                                       args.backend, POINT_SEED)
            ctx["points"][name] = {"points": points, "near_surface": near, "picked_at_size": size}
            log(f"{name}: {len(points)} control points, {near} of them ok and "
                f"{NEAR_SURFACE_M[0] * 100:.0f}–{NEAR_SURFACE_M[1] * 100:.0f} cm from a surface")
        points = ctx["points"][name]["points"]
        gc.collect()
        gc.disable()
        try:
            many, one = time_forces(vol, points, points[:1], args.n, args.step, args.backend, args.queries)
        finally:
            gc.enable()
        rec = {"workload": name, "size": size, "repeat": repeat, "points": len(points)}
        parts = []
        for key, t, count in (("", many, len(points)), ("_1pt", one, 1)):
            py, cpp = np.asarray(t["python_ms"]), np.asarray(t["cpp_ms"])
            rec.update({f"python{key}_ms": t["python_ms"], f"cpp{key}_ms": t["cpp_ms"],
                        f"median{key}_ms": float(np.median(py)), f"median_cpp{key}_ms": float(np.median(cpp))})
            parts.append(f"{count} point{'s' if count != 1 else ''} {np.median(py):.3f} ms (C++ {np.median(cpp):.3f} ms, "
                         f"+{np.median((py - cpp) * 1e3):.0f} µs)")
        ctx["forces"].append(rec)
        log(f"{label}: forces {', '.join(parts)} (medians of {args.queries} calls)")
    if peer is not None:
        peer.volume = None  # ours goes when this returns


# ---------------------------------------------------------------------------------------------
# Summary, table and files.

def summarise(ctx, workloads):
    rows = []
    for w in workloads:
        for size in ctx["sizes"]:
            recs = [r for r in ctx["integration"]
                    if r["workload"] == w["name"] and r["size"] == size and not r["warmup"]]
            if not recs:
                continue
            row = {"workload": w["name"], "size": size, "frames_timed": len(recs),
                   "ours_python_ms": stats(r["ours_python_ms"] for r in recs),
                   "ours_cpp_ms": stats(r["ours_cpp_ms"] for r in recs),
                   "ours_gpu_ms": stats(r.get("ours_gpu_ms") for r in recs),
                   "overhead": stats(r["overhead"] for r in recs),
                   "overhead_ms": stats(r["overhead_ms"] for r in recs),
                   "open3d_ms": stats(r.get("open3d_ms") for r in recs),
                   "open3d_prep_ms": stats(r.get("open3d_prep_ms") for r in recs),
                   "ratio": stats(r.get("ratio") for r in recs)}
            forces = [x for x in ctx["forces"] if x["workload"] == w["name"] and x["size"] == size]
            row["forces_points"] = forces[0]["points"] if forces else None
            for key, rec_key in (("forces", ""), ("forces_1pt", "_1pt")):
                # Per call: the Python wall time and the C++ time measured inside that same call.
                calls = [(py, cpp) for x in forces for py, cpp in zip(x[f"python{rec_key}_ms"], x[f"cpp{rec_key}_ms"])]
                row[f"{key}_python_ms"] = stats(py for py, _ in calls)
                row[f"{key}_cpp_ms"] = stats(cpp for _, cpp in calls)
                row[f"{key}_overhead"] = stats((py - cpp) / cpp for py, cpp in calls if cpp > 0)
                row[f"{key}_overhead_us"] = stats((py - cpp) * 1e3 for py, cpp in calls)
            rows.append(row)
    return rows


def markdown(ctx, rows, machine, device):
    args = ctx["args"]
    frames_each = {name: fr["depth"].shape[0] for name, fr in ctx["frames"].items()}
    lines = [
        "| workload | size | ours Python integrate ms | C++ integrate ms | overhead % | Open3D ms | Open3D / ours |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['workload']} | {r['size']}³ | {cell(r['ours_python_ms'])} | {cell(r['ours_cpp_ms'])} | "
                     f"{cell(r['overhead'], 100, 1)} | {cell(r['open3d_ms'])} | "
                     f"{cell(r['ratio'], digits=2, suffix='×')} |")
    if args.queries > 0 and any(r["forces_python_ms"] for r in rows):
        lines += ["", f"| workload | size | points | Python forces µs (n={args.n}, step={args.step}) | "
                      "C++ forces µs | overhead % | Python − C++ µs (median) |",
                  "|---|---|---|---|---|---|---|"]
        for r in rows:
            if r["forces_python_ms"] is None:
                continue
            for key, count in (("forces", r["forces_points"]), ("forces_1pt", 1)):
                us = r[f"{key}_overhead_us"]
                lines.append(f"| {r['workload']} | {r['size']}³ | {count} | {cell(r[f'{key}_python_ms'], 1e3)} | "
                             f"{cell(r[f'{key}_cpp_ms'], 1e3)} | {cell(r[f'{key}_overhead'], 100, 1)} | "
                             f"{'—' if us is None else fmt_num(us['median'])} |")

    notes = [
        f"Device: {device['name']} ({device['type']}, {device['driver_info']}); CPU {machine['cpu']}, "
        f"{machine['logical_cpus']} logical cores; load average (1 min) {machine['load_average_start']:.2f} at start, "
        f"{machine['load_average_end']:.2f} at end; Python {machine['python']}, NumPy {machine['numpy']}"
        + (f", Open3D {ctx['o3d'].__version__}" if ctx["o3d"] is not None else "") + f"; git {machine['git']}.",
        f"Command: `{machine['command']}`.",
        f"Volumes: N³ voxels over a {EDGE_M} m cube (voxel {EDGE_M}/N m), μ = {TRUNCATION_M} m, average merging, "
        f"float32. Frames rendered in-process (forcefield.render, D435 noise), 640×480: "
        + "; ".join(f"{w['name']} = {w['about']}, {frames_each[w['name']]} frames, min corner {w['min_corner_m']}"
                    for w in ctx["workloads"]) + ". "
        f"Each figure: median [min–max] over frames × {args.repeats} repeat(s), after an untimed warm-up volume; "
        "a new volume per repeat and the first frame of each volume discarded (pipeline creation, first touch).",
        "Integration: ours = wall time of the Python call Volume.integrate; C++ = Volume.last_integration_host_ms "
        "(ProjectiveIntegrator::integrate inside the binding); overhead = (Python − C++)/C++ per frame. "
        + ("Open3D = UniformTSDFVolume.integrate (Python, same grid, origin and truncation; RGBDImage built "
           "beforehand, not timed in the ratio); ratio per frame, the two interleaved in alternating order. "
           if ctx["o3d"] is not None else "Open3D not run (--no-open3d). ")
        + "Python's share in ms (Python − C++ per frame): "
        + "; ".join(f"{r['workload']} {r['size']}³ {cell(r['overhead_ms'])}" for r in rows) + ".",
    ]
    if args.queries > 0:
        notes.append(
            f"Forces: Volume.forces(points, n={args.n}, step={args.step}) on the fused volume (idle, backend "
            f"'{ctx['backend']}'), {args.queries} calls per repeat for {args.points} points and for 1 point, "
            "alternating, paced at 1 kHz; points drawn per workload (seeded) where the query is ok and "
            f"{NEAR_SURFACE_M[0] * 100:.0f}–{NEAR_SURFACE_M[1] * 100:.0f} cm from a surface. Python = wall time of "
            "the call; C++ = Volume.last_forces_host_ms read right after it (ForceQuery::compute inside the "
            "binding: the same call, voxels and points); overhead = (Python − C++)/C++ per call, median "
            "[min–max] over all calls of all repeats; Python − C++ is the same difference in µs, the per-call "
            "cost a 1 kHz loop pays (1 ms period).")
    for c in ctx["checks"]:
        notes.append(f"Same fusion check ({c['workload']} {c['size']}³, repeat 1): median |ours − Open3D| "
                     f"{c['median_abs_diff_voxels']:.1e} voxel over {c['near_surface_voxels']} near-surface voxels; "
                     f"observed {c['our_observed_fraction'] * 100:.1f} % (ours) / "
                     f"{c['open3d_observed_fraction'] * 100:.1f} % (Open3D) of the volume.")
    goals = []
    for r in rows:
        if r["size"] != 256:
            continue
        g = f"{r['workload']} 256³: overhead median {r['overhead']['median'] * 100:.1f} % (goal < 5 %)"
        if r["ratio"] is not None:
            g += f", Open3D/ours median {r['ratio']['median']:.2f}× (goal ≥ 2×)"
        goals.append(g)
    notes.append("Goals: " + ("; ".join(goals) if goals else "256³ not run."))
    for s in ctx["skipped"]:
        notes.append(f"Skipped: {s['workload']} {s['size']}³ {s.get('what', '')}: {s['why']}")
    return "\n".join(lines) + "\n\n" + "\n\n".join(notes) + "\n"


CSV_STATS = ("ours_python_ms", "ours_cpp_ms", "ours_gpu_ms", "overhead", "overhead_ms", "open3d_ms",
             "open3d_prep_ms", "ratio", "forces_python_ms", "forces_cpp_ms", "forces_overhead",
             "forces_overhead_us", "forces_1pt_python_ms", "forces_1pt_cpp_ms", "forces_1pt_overhead",
             "forces_1pt_overhead_us")


def csv_rows(rows):
    header = ["workload", "size", "frames_timed", "forces_points"]
    for k in CSV_STATS:
        header += [f"{k}_{q}" for q in ("median", "min", "max", "p10", "p90")]
    out = [header]
    for r in rows:
        line = [r["workload"], r["size"], r["frames_timed"], r["forces_points"]]
        for k in CSV_STATS:
            s = r[k]
            line += [("" if s is None else f"{s[q]:.6g}") for q in ("median", "min", "max", "p10", "p90")]
        out.append(line)
    return out


def check_out_dir(out):
    """An existing --out must be a folder holding nothing but this script's files (never clobber)."""
    if out.exists():
        if not out.is_dir():
            sys.exit(f"bench_python: --out {out}: exists and is not a folder")
        extra = set(os.listdir(out)) - {"results.json", "results.csv"}
        if extra:
            sys.exit(f"bench_python: --out {out}: holds other files ({', '.join(sorted(extra)[:5])}); "
                     "name a new or a previous bench_python folder")


def write_outputs(out, results, table):
    """results.json and results.csv into a temporary folder beside `out`, then renamed into place."""
    check_out_dir(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp's 0700 is not what a results folder should have
        with open(tmp / "results.json", "w") as f:
            json.dump(results, f, indent=1)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        with open(tmp / "results.csv", "w", newline="") as f:
            csv.writer(f).writerows(table)
            f.flush()
            os.fsync(f.fileno())
        if out.exists():
            old = out.parent / f".{out.name}.old-{os.getpid()}"
            os.rename(out, old)
            os.rename(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


# ---------------------------------------------------------------------------------------------

def parse_args():
    p = argparse.ArgumentParser(
        description="Python overhead of forcefield.Volume.integrate/forces over the C++ calls, and forcefield "
                    "vs Open3D's Python UniformTSDFVolume.integrate, on the same frames (see the file's docstring).")
    p.add_argument("--sizes", default="256", help="comma-separated voxels per axis (default 256; e.g. 128,256; "
                                                   "512 works on lavapipe but is slow, and Open3D needs ~6 GiB)")
    p.add_argument("--frames", type=int, default=10, help="frames per volume, the first discarded (default 10)")
    p.add_argument("--repeats", type=int, default=3, help="volumes per workload and size (default 3)")
    p.add_argument("--workloads", default="paper,wide",
                   help=f"comma-separated: {', '.join(WORKLOADS)} or scene .json files (default paper,wide)")
    p.add_argument("--out", type=Path, help="write results.json and results.csv into this folder (atomically)")
    p.add_argument("--no-open3d", action="store_true", help="leave Open3D out")
    p.add_argument("--points", type=int, default=64, help="control points per forces() call (default 64)")
    p.add_argument("--n", type=int, default=3, help="forces neighbourhood size n (default 3, the module's and "
                                                     "the paper's)")
    p.add_argument("--step", type=int, default=2, help="forces sample step s (default 2, the module's and "
                                                        "the paper's)")
    p.add_argument("--backend", default="auto", choices=("auto", "device", "host"), help="forces backend")
    p.add_argument("--queries", type=int, default=200,
                   help="timed forces() calls per case and repeat (0 = no forces)")
    p.add_argument("--check-max-size", type=int, default=256,
                   help="compare ours with Open3D voxel by voxel up to this size (default 256)")
    p.add_argument("--device", default=None, help="device name substring (default $FORCEFIELD_DEVICE or the best)")
    args = p.parse_args()
    try:
        args.size_list = sorted({int(s) for s in args.sizes.split(",") if s.strip()})
    except ValueError:
        p.error("--sizes takes comma-separated integers, e.g. 128,256")
    if not args.size_list or min(args.size_list) < 8:
        p.error("--sizes: every size must be >= 8")
    if args.frames < 2:
        p.error("--frames must be >= 2 (the first frame of each volume is warm-up)")
    if args.repeats < 1:
        p.error("--repeats must be >= 1")
    if args.queries < 0:
        p.error("--queries must be >= 0")
    args.workload_list = [w.strip() for w in args.workloads.split(",") if w.strip()]
    if not args.workload_list:
        p.error("--workloads: name at least one")
    return args


def main():
    args = parse_args()
    if args.out is not None:
        args.out = args.out.resolve()
        check_out_dir(args.out)
    ff = import_forcefield()
    o3d = None
    if not args.no_open3d:
        # Open3D's OpenMP runtime (libgomp) reads its wait policy when it loads, here: with the
        # default its workers spin after each frame on the cores our next frame needs (bench_fusion
        # measured our case after Open3D 1.3x slower, docs/bench.md). A policy already set is kept.
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
        try:
            import open3d as o3d
        except ImportError as e:
            sys.exit(f"bench_python: cannot import open3d ({e}); install python3-open3d or pass --no-open3d")
    if args.queries > 0 and not 1 <= args.points <= ff.MAX_CONTROL_POINTS:
        sys.exit(f"bench_python: --points must be in [1, {ff.MAX_CONTROL_POINTS}]")
    machine = machine_info()
    machine["forcefield_module"] = getattr(ff, "__file__", None)
    machine["open3d"] = o3d.__version__ if o3d is not None else None

    t0 = time.perf_counter()
    engine = ff.Engine(device=args.device)
    device = engine.device
    log(f"engine on {device['name']} ({device['type']}, {device['driver_info']}) in {time.perf_counter() - t0:.1f} s")
    workloads = [resolve_workload(w) for w in args.workload_list]
    ctx = {"ff": ff, "o3d": o3d, "args": args, "engine": engine, "sizes": args.size_list, "workloads": workloads,
           "frames": {}, "peers": {}, "integration": [], "forces": [], "checks": [], "skipped": [],
           "points": {}, "backend": None}
    for w in workloads:
        ctx["frames"][w["name"]] = render_frames(ff, w, args.frames)
        if o3d is not None:
            ctx["peers"][w["name"]] = Open3DPeer(o3d, ctx["frames"][w["name"]])

    warm_up(ctx, workloads[0], ctx["frames"][workloads[0]["name"]], args.size_list[0])
    # Repeats outermost, so that drift of the machine's state spreads over every case.
    for repeat in range(args.repeats):
        for w in workloads:
            for size in args.size_list:
                run_case(ctx, repeat, w, ctx["frames"][w["name"]], size)
    machine["load_average_end"] = os.getloadavg()[0]

    rows = summarise(ctx, workloads)
    table_md = markdown(ctx, rows, machine, device)
    print(table_md, end="")
    if args.out is not None:
        results = {
            "about": "benchmarks/bench_python.py: Python overhead of forcefield's integrate/forces and Open3D's "
                     "Python UniformTSDFVolume.integrate on the same frames; ms unless named otherwise; overhead "
                     "and ratio as fractions; warm-up frames are in 'integration' with warmup=true and are left "
                     "out of 'summary'",
            "settings": {"sizes": args.size_list, "frames": args.frames, "repeats": args.repeats,
                         "workloads": [{k: v for k, v in w.items()} for w in workloads],
                         "edge_m": EDGE_M, "truncation_m": TRUNCATION_M, "merge": "average",
                         "open3d": o3d is not None, "points": args.points, "n": args.n, "step": args.step,
                         "backend": args.backend, "backend_used": ctx["backend"], "queries": args.queries,
                         "loop_period_s": LOOP_PERIOD_S},
            "machine": machine,
            "device": device,
            "frames": {name: {"count": int(fr["depth"].shape[0]), "width": fr["width"], "height": fr["height"],
                              "noise": fr["noise"], "valid_fraction": fr["valid_fraction"],
                              "min_depth_m": fr["min_depth_m"], "max_depth_m": fr["max_depth_m"]}
                       for name, fr in ctx["frames"].items()},
            "control_points": {name: {"points": p["points"].tolist(), "near_surface": p["near_surface"],
                                      "picked_at_size": p["picked_at_size"]} for name, p in ctx["points"].items()},
            "integration": ctx["integration"],
            "forces": ctx["forces"],
            "checks": ctx["checks"],
            "skipped": ctx["skipped"],
            "summary": rows,
            "markdown": table_md,
        }
        write_outputs(args.out, results, csv_rows(rows))
        log(f"wrote {args.out}/results.json and results.csv")


if __name__ == "__main__":
    main()
