"""examples/stream_dataset.py end to end against a fake service (control REP, ingest PULL, a
segment whose results a thread writes for every pose): every step prints the wrench the service
wrote for that step's pose, every frame arrives, and the set is unregistered at the end."""

import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import zmq

import forcefield_client as ff
from conftest import REPO, needs_realtime
from fake_service import FakeControlServer, FakeSegment, now_ns
from test_datasets import make_dataset

EXAMPLE = os.path.join(REPO, "examples", "stream_dataset.py")


def run_example(args, env_extra=None, timeout=60):
    env = dict(os.environ, PYTHONPATH=os.path.join(REPO, "python"), PYTHONDONTWRITEBYTECODE="1")
    env.update(env_extra or {})
    return subprocess.run([sys.executable, EXAMPLE] + args, capture_output=True, text=True, env=env, timeout=timeout)


def test_help():
    out = run_example(["--help"])
    assert out.returncode == 0
    for option in ("--dataset", "--rate", "--name", "--points", "--line-from", "--line-to", "--steps"):
        assert option in out.stdout


def test_bad_arguments(tmp_path):
    out = run_example(["--dataset", str(tmp_path), "--rate", "0"])
    assert out.returncode == 2 and "--rate" in out.stderr
    out = run_example(["--dataset", str(tmp_path / "absent")])
    assert out.returncode == 1 and "not a folder" in out.stderr


def test_no_service(tmp_path):
    ds = make_dataset(tmp_path / "ds")
    out = run_example(["--dataset", str(ds), "--name", "nobody", "--timeout-ms", "300"], {"XDG_RUNTIME_DIR": str(tmp_path)})
    assert out.returncode == 1 and "no forcefield service answers" in out.stderr


@needs_realtime
def test_streams_moves_and_prints_the_wrench(tmp_path):
    ds = make_dataset(tmp_path / "ds", n=5)
    points = tmp_path / "p.csv"
    points.write_text("x,y,z\n0,0,0.05\n0.01,0,0\n")
    run_dir = tmp_path / "run" / "forcefield"
    run_dir.mkdir(parents=True)
    seg = FakeSegment()
    frames, state = [], {"set": None, "stop": False}

    def handler(r):
        if r["op"] == "register_set":
            seg.register(2, r["points_L"], generation=3, name=r["name"], pid=r["pid"])
            state["set"] = 2
            return {"v": 1, "ok": True, "set": 2, "generation": 3, "segment": seg.name}
        if r["op"] == "status":
            return {"v": 1, "ok": True, "frames": {"received": len(frames), "integrated": len(frames), "dropped": 0,
                                                   "rejected": {}}}
        return {"v": 1, "ok": True}

    ctx = zmq.Context.instance()
    pull = ctx.socket(zmq.PULL)
    pull.bind(f"ipc://{run_dir}/svc.ingest")
    control = FakeControlServer(f"ipc://{run_dir}/svc.control", handler)

    def service():  # the real-time loop: a result for every new pose, force_R = (0, 0, z of the pose)
        last = 0
        while not state["stop"]:
            seg.heartbeat()
            while pull.poll(0):
                frames.append(ff.decode_frame_header(pull.recv()))
            if state["set"] is not None:
                got = seg.read_pose(2)
                if got and got[0] > last:
                    pose_seq, stamp, t, q = got
                    seg.write_result(2, pose_seq=pose_seq, pose_stamp_ns=stamp, generation=3, point_count=2, n_cp=2,
                                     force_R=(0.0, 0.0, t[2]), torque_R=(0.5, 0.0, 0.0), map_frames=len(frames),
                                     points=[((0, 0, 1), 0.1, 1, 27)] * 2)
                    last = pose_seq
            time.sleep(0.0005)

    th = threading.Thread(target=service, daemon=True)
    th.start()
    try:
        out = run_example(["--dataset", str(ds), "--rate", "20", "--name", "svc", "--points", str(points),
                           "--line-from", "0,0,0.4", "--line-to", "0,0,0.2", "--wait-ms", "2000"],
                          {"XDG_RUNTIME_DIR": str(tmp_path / "run")})
    finally:
        state["stop"] = True
        th.join(5)
        control.close()
        pull.close(linger=0)
        seg.close()
    assert out.returncode == 0, out.stderr
    rows = [line.split() for line in out.stdout.splitlines() if not line.startswith("#")]
    assert len(rows) == 5
    for step, row in enumerate(rows):
        assert row[0] == str(step) and row[1] == str(step)
        z = 0.4 - 0.05 * step
        assert np.allclose([float(v) for v in row[2].split(",")], [0, 0, z])
        assert row[4] == "2"
        assert np.allclose([float(v) for v in row[5].split(",")], [0, 0, z])  # the wrench of this step's pose
        assert row[8] == "ok"
    assert len(frames) == 5 and [f["frame_seq"] for f in frames] == [1, 2, 3, 4, 5]
    assert all(f["depth_scale"] == 5000 and f["max_depth_m"] == 4.0 for f in frames)
    ops = [r["op"] for r in control.requests]
    assert ops == ["register_set", "unregister_set", "status"]
    assert control.requests[1] == {"v": 1, "op": "unregister_set", "set": 2, "generation": 3}
    assert control.requests[0]["points_L"] == [[0, 0, 0.05], [0.01, 0, 0]]
    assert "# frames sent 5, dropped 0" in out.stdout
