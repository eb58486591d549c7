#!/usr/bin/env python3
"""Streams a TUM-layout dataset (as `forcefield render` writes it) to a running `forcefield serve`,
registers one control-point set, moves it along a straight line in the world frame and prints the
wrench at every step.

    forcefield render --scene host/scenes/paper_cylinder.json --out /tmp/ds
    forcefield serve &
    PYTHONPATH=python python3 examples/stream_dataset.py --dataset /tmp/ds --rate 10

Each tick (1 / --rate seconds) sends the next depth frame (ingest plane, never blocking: a frame
the service cannot take now is counted as dropped), writes the next pose T_W_L of the set
(real-time plane), waits up to --wait-ms for its result and prints one line:

    step  frame  t_W_L [m]  map_frames  n_cp  force_R [1/m]  torque_R [1/m*m]  flags

Frames are stamped with this host's CLOCK_MONOTONIC at sending (the replay is the sensor), and the
dataset's poses T_W_C go with them. The link frame L keeps the world's orientation; its origin
moves from --line-from to --line-to in --steps steps (default: one per frame).
"""

import argparse
import os
import sys
import time

import numpy as np

try:
    import forcefield_client as ff
except ImportError:  # run from a checkout without PYTHONPATH=python
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))
    import forcefield_client as ff
from forcefield_client.datasets import DatasetError, read_depth_png, read_points_csv, read_tum_dataset

# Four points 2 cm around the link's origin, when no --points file is given.
DEFAULT_POINTS_L = [(0.02, 0.0, 0.0), (-0.02, 0.0, 0.0), (0.0, 0.02, 0.0), (0.0, -0.02, 0.0)]


def vector3(text):
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected X,Y,Z in metres") from None
    if len(values) != 3 or not all(np.isfinite(values)):
        raise argparse.ArgumentTypeError(f"{text!r}: expected three finite numbers X,Y,Z in metres")
    return np.array(values)


def positive(kind):
    def parse(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a {kind.__name__}") from None
        if not v > 0:
            raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
        return v
    return parse


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dataset", required=True, help="TUM-layout folder: depth.txt, groundtruth.txt, camera.json, depth/*.png")
    p.add_argument("--rate", type=positive(float), default=10.0, help="frames and steps per second (default 10)")
    p.add_argument("--name", default="default", help="the service's --name (default 'default')")
    p.add_argument("--points", help="CSV of control points x,y,z in the link frame L, metres, at most 64 "
                                    "(default: 4 points 2 cm around L's origin)")
    p.add_argument("--set-name", default="stream_dataset", help="name of the registered set")
    p.add_argument("--line-from", type=vector3, default=vector3("0,0,0.30"), metavar="X,Y,Z",
                   help="L's origin in W at the first step, metres (default 0,0,0.30)")
    p.add_argument("--line-to", type=vector3, default=vector3("0,0,0.12"), metavar="X,Y,Z",
                   help="L's origin in W at the last step, metres (default 0,0,0.12)")
    p.add_argument("--steps", type=positive(int), help="steps along the line (default: one per frame)")
    p.add_argument("--wait-ms", type=positive(float), default=50.0, help="how long to wait for each result (default 50)")
    p.add_argument("--control", help="the service's control endpoint (default: from --name)")
    p.add_argument("--ingest", help="the service's ingest endpoint (default: from --name)")
    p.add_argument("--timeout-ms", type=positive(int), default=2000, help="how long a control request waits (default 2000)")
    return p.parse_args(argv)


def flags_of(r):
    words = [w for w, on in (("stale", r.stale), ("service_gone", r.service_gone), ("set_gone", r.set_gone),
                             ("pose_invalid", r.pose_invalid), ("map_changed", r.map_changed), ("busy", r.busy),
                             ("no_result", not r.has_result), ("late", r.timed_out)) if on]
    return ",".join(words) or "ok"


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        dataset = read_tum_dataset(args.dataset)
        points_L = read_points_csv(args.points, max_points=64) if args.points else np.array(DEFAULT_POINTS_L)
    except DatasetError as e:
        print(f"stream_dataset: {e}", file=sys.stderr)
        return 1
    cam = dataset.camera
    depth_range = dict(min_depth_m=cam.min_depth_m if cam.min_depth_m is not None else 0.0,
                       max_depth_m=cam.max_depth_m if cam.max_depth_m is not None else 10.0)
    steps = args.steps or len(dataset.frames)
    period_s = 1.0 / args.rate

    with ff.Client(args.name, endpoint=args.control, ingest=args.ingest, timeout_ms=args.timeout_ms) as client:
        client.open_ingest()  # connects while the set is registered, so the first frame is not dropped
        try:
            rt = client.register_set(args.set_name, points_L)
        except (TimeoutError, ff.ServiceError) as e:
            print(f"stream_dataset: {e}", file=sys.stderr)
            return 1
        print(f"# set {rt.set_index} (generation {rt.generation}) in {rt.segment_name}: {rt.point_count} points; "
              f"{len(dataset.frames)} frames at {args.rate:g} Hz, {steps} steps from "
              f"{args.line_from.tolist()} to {args.line_to.tolist()} m; doorbell {ff.doorbell_mode()}")
        print("# step frame t_W_L_m map_frames n_cp force_R force_R_norm torque_R flags")
        sent = dropped = 0
        try:
            next_tick = time.monotonic()
            for step in range(steps):
                frame_note = "-"
                if step < len(dataset.frames):
                    f = dataset.frames[step]
                    depth = read_depth_png(f.depth_path)
                    if depth.shape != (cam.height, cam.width):
                        print(f"stream_dataset: {f.depth_path} is {depth.shape[1]}x{depth.shape[0]}, camera.json says "
                              f"{cam.width}x{cam.height}", file=sys.stderr)
                        return 1
                    ok = client.send_frame(depth, T_W_C=f.T_W_C, K=cam.K, depth_scale=cam.depth_scale, **depth_range)
                    sent += ok
                    dropped += not ok
                    frame_note = str(step) if ok else "dropped"
                s = step / (steps - 1) if steps > 1 else 1.0
                T_W_L = np.eye(4)
                T_W_L[:3, 3] = (1 - s) * args.line_from + s * args.line_to
                pose_seq = rt.write_pose(T_W_L)
                r = rt.wait_result(pose_seq, timeout_s=args.wait_ms / 1000.0)
                print(f"{step} {frame_note} {','.join(f'{v:.4f}' for v in T_W_L[:3, 3])} {r.map_frames} {r.n_cp} "
                      f"{','.join(f'{v:.4f}' for v in r.force_R)} {np.linalg.norm(r.force_R):.4f} "
                      f"{','.join(f'{v:.4f}' for v in r.torque_R)} {flags_of(r)}", flush=True)
                if r.service_gone:
                    print("stream_dataset: the service is gone", file=sys.stderr)
                    return 1
                next_tick += period_s
                delay = next_tick - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                else:
                    next_tick = time.monotonic()  # behind (slow PNG decoding?): do not try to catch up
        except KeyboardInterrupt:
            pass
        finally:
            try:
                client.unregister_set(rt)
            except (TimeoutError, ff.ServiceError) as e:
                print(f"stream_dataset: unregister: {e}", file=sys.stderr)
        print(f"# frames sent {sent}, dropped {dropped}")
        try:
            st = client.status()
            frames = st.get("frames", {})
            print(f"# service: frames received {frames.get('received')}, integrated {frames.get('integrated')}, "
                  f"dropped {frames.get('dropped')}, rejected {frames.get('rejected')}")
        except (TimeoutError, ff.ServiceError, ff.ProtocolError) as e:
            print(f"stream_dataset: status: {e}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
