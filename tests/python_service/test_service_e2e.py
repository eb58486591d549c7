"""End to end through the Python client: `forcefield serve` started as a separate process, a rendered
scene streamed with Client.send_frame (16UC1 frames as the PNGs hold them), a control-point set
registered, forces read from shared memory with RealtimeSet — and compared with `forcefield query`
on the volume the service saved (the same check as tests/service/test_service_e2e.cpp makes for
the C++ client).

FORCEFIELD_BINARY names the program (CTest sets it)."""

import json
import os
import subprocess
import tempfile
import time

import numpy as np
import pytest

import forcefield_client as ff
from forcefield_client.datasets import read_depth_png, read_tum_dataset

BINARY = os.environ.get("FORCEFIELD_BINARY", "")
# `forcefield query` prints 9 significant digits; values read back from its CSV are within 1e-8
# relative of what it computed: these bounds hold that with margin (1/m for forces, m for d).
QUERY_CSV_REL_TOLERANCE = 1e-7
QUERY_CSV_ABS_TOLERANCE = 1e-9
WAIT_S = 60.0  # generous: the sanitizer builds run several times slower

SCENE = {
    "solids": [
        {"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]},
        {"type": "box", "center": [0.05, 0.0, 0.04], "size": [0.08, 0.06, 0.08]},
        {"type": "sphere", "center": [-0.06, 0.03, 0.03], "radius": 0.03},
    ],
    "camera": {"width": 160, "height": 120, "fx": 150, "fy": 150, "cx": 79.5, "cy": 59.5,
               "min_depth_m": 0.1, "max_depth_m": 3.0},
    "trajectory": {"type": "orbit", "center": [0, 0, 0.04], "radius_m": 0.45, "height_m": 0.30,
                   "start_deg": -150, "end_deg": -30, "frames": 30},
    "noise": {"model": "none"},
}
VOLUME = ["--resolution", "64", "--size-m", "0.32", "--min-corner-m", "-0.16,-0.16,-0.04", "--truncation-m", "0.03"]
POINTS_L = np.array([[0.0, 0.0, 0.0], [0.02, 0.0, 0.0], [0.0, 0.02, 0.01], [-0.02, -0.01, 0.02]])


def close(a, b):
    return abs(a - b) <= QUERY_CSV_ABS_TOLERANCE + QUERY_CSV_REL_TOLERANCE * max(abs(a), abs(b))


def run(args, env, **kw):
    return subprocess.run([BINARY] + args, env=env, capture_output=True, text=True, timeout=300, **kw)


def start_service(work, name, args, env):
    """`forcefield serve --name NAME --quiet ARGS` with its output in WORK/serve.log, and a client
    once it answers (its ingest socket open)."""
    log = open(os.path.join(work, "serve.log"), "w")
    service = subprocess.Popen([BINARY, "serve", "--name", name, "--quiet"] + args, env=env, stdout=log, stderr=log)
    client = ff.Client(name=name, timeout_ms=5000, max_queued_frames=100)
    deadline = time.monotonic() + WAIT_S
    while True:
        assert service.poll() is None, open(log.name).read()
        try:
            client.status()
            break
        except TimeoutError:
            assert time.monotonic() < deadline, "the service did not answer"
    client.open_ingest()
    time.sleep(0.2)
    return service, log, client


def send_dataset_frame(client, frame, cam, **extra):
    """Sends one dataset frame as the PNG holds it (16UC1), retrying until the ingest plane takes it."""
    raw = read_depth_png(frame.depth_path)
    deadline = time.monotonic() + WAIT_S
    while not client.send_frame(raw, T_W_C=frame.T_W_C, intrinsics=(cam.fx, cam.fy, cam.cx, cam.cy),
                                depth_scale=cam.depth_scale, stamp_ns=int(round(frame.timestamp_s * 1e9)),
                                min_depth_m=cam.min_depth_m, max_depth_m=cam.max_depth_m, **extra):
        assert time.monotonic() < deadline, "the ingest plane never took a frame"
        time.sleep(0.01)


def stop_service(client, service, log):
    """Asks the service to stop and checks that it exits cleanly (status 0: no validation message)."""
    client.stop()
    assert service.wait(timeout=WAIT_S) == 0, open(log.name).read()


def reap(service, log):
    """Kills the service if a failed assertion left it running."""
    if service.poll() is None:
        service.kill()
        service.wait()
    log.close()


def wait_integrated(client, frames):
    deadline = time.monotonic() + WAIT_S
    while client.status()["frames"]["integrated"] < frames:
        assert time.monotonic() < deadline, "a frame was not integrated"
        time.sleep(0.01)


@pytest.mark.skipif(not BINARY, reason="FORCEFIELD_BINARY is not set (CTest sets it)")
def test_python_client_forces_equal_query_on_the_saved_volume():
    with tempfile.TemporaryDirectory(prefix="ff-pye2e-") as work:
        runtime = os.path.join(work, "runtime")
        os.mkdir(runtime, 0o700)
        env = dict(os.environ, XDG_RUNTIME_DIR=runtime)
        os.environ["XDG_RUNTIME_DIR"] = runtime  # the client derives the default endpoints from it
        scene = os.path.join(work, "scene.json")
        with open(scene, "w") as f:
            json.dump(SCENE, f)
        dataset_dir = os.path.join(work, "dataset")
        r = run(["render", "--scene", scene, "--out", dataset_dir], env)
        assert r.returncode == 0, r.stderr
        name = f"py-{os.getpid()}"
        service, log, client = start_service(work, name, ["--n", "7", "--step", "1", "--stale-after-ms", "60000"] + VOLUME,
                                             env)
        try:
            dataset = read_tum_dataset(dataset_dir)
            cam = dataset.camera
            for i, frame in enumerate(dataset.frames):
                send_dataset_frame(client, frame, cam)
                wait_integrated(client, i + 1)
            status = client.status()
            assert status["frames"]["dropped"] == 0 and status["frames"]["integrated"] == len(dataset.frames)

            T_L_R = np.eye(4)
            T_L_R[:3, 3] = [0.0, 0.0, -0.05]
            rt = client.register_set("py_link", POINTS_L, T_L_R=T_L_R)
            angle, axis = 0.3, np.array([0.2, 0.1, 1.0]) / np.linalg.norm([0.2, 0.1, 1.0])
            K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
            T_W_L = np.eye(4)
            T_W_L[:3, :3] = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
            T_W_L[:3, 3] = [0.03, 0.01, 0.095]
            seq = rt.write_pose(T_W_L)
            result = rt.wait_result(seq, timeout_s=WAIT_S)
            assert result.valid, result
            assert result.map_frames == len(dataset.frames)
            assert result.map_stamp_ns == int(round(dataset.frames[-1].timestamp_s * 1e9))

            saved = os.path.join(work, "saved")
            client.save(saved)
            p_W = (T_W_L[:3, :3] @ POINTS_L.T).T + T_W_L[:3, 3]
            points_csv = os.path.join(work, "points.csv")
            np.savetxt(points_csv, p_W, delimiter=",", fmt="%.17g")
            T_W_R = T_W_L @ T_L_R
            R = T_W_R[:3, :3]
            w = np.sqrt(max(0.0, 1 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
            q = [(R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w), w]
            ref = ",".join(f"{v:.17g}" for v in list(T_W_R[:3, 3]) + q)
            forces_csv, wrench_csv = os.path.join(work, "forces.csv"), os.path.join(work, "wrench.csv")
            r = run(["query", "--volume", saved, "--points", points_csv, "--n", "7", "--step", "1", "--ref-pose", ref,
                     "--out", forces_csv, "--wrench-out", wrench_csv], env)
            assert r.returncode == 0, r.stderr
            rows = [line.split(",") for line in open(forces_csv).read().splitlines()[1:] if not line.startswith("#")]
            assert len(rows) == len(POINTS_L)
            felt = 0
            for i, row in enumerate(rows):
                for k in range(3):
                    assert close(result.force_W[i, k], float(row[3 + k])), (i, k, result.force_W[i], row)
                assert close(result.distance_m[i], float(row[6])), (i, result.distance_m[i], row)
                felt += np.linalg.norm(result.force_W[i]) > 0
            assert felt >= 2, "the control points should feel the box or the sphere"
            wrench = [float(v) for v in open(wrench_csv).read().splitlines()[1].split(",")]
            for k in range(3):
                assert close(result.force_R[k], wrench[k]), (k, result.force_R, wrench)
                assert close(result.torque_R[k], wrench[3 + k]), (k, result.torque_R, wrench)
            assert result.n_cp == int(wrench[6])
            stop_service(client, service, log)
        finally:
            reap(service, log)


@pytest.mark.skipif(not BINARY, reason="FORCEFIELD_BINARY is not set (CTest sets it)")
def test_stream_dataset_example_against_a_live_service():
    """examples/stream_dataset.py as a user runs it: frames streamed, a set moved, a wrench per step."""
    example = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "examples", "stream_dataset.py")
    with tempfile.TemporaryDirectory(prefix="ff-pyex-") as work:
        runtime = os.path.join(work, "runtime")
        os.mkdir(runtime, 0o700)
        env = dict(os.environ, XDG_RUNTIME_DIR=runtime)
        scene = os.path.join(work, "scene.json")
        with open(scene, "w") as f:
            json.dump(SCENE, f)
        dataset_dir = os.path.join(work, "dataset")
        assert run(["render", "--scene", scene, "--out", dataset_dir], env).returncode == 0
        name = f"pyex-{os.getpid()}"
        os.environ["XDG_RUNTIME_DIR"] = runtime
        service, log, client = start_service(work, name, ["--stale-after-ms", "60000"] + VOLUME, env)
        try:
            steps = 12
            r = subprocess.run(["/usr/bin/python3", example, "--dataset", dataset_dir, "--name", name, "--rate", "20",
                                "--steps", str(steps), "--line-from", "0.0,0.0,0.1", "--line-to", "0.06,0.0,0.1",
                                "--wait-ms", "2000"], env=env, capture_output=True, text=True, timeout=300)
            assert r.returncode == 0, r.stdout + r.stderr
            lines = [line for line in r.stdout.splitlines() if line and not line.startswith("#")]
            assert len(lines) == steps, r.stdout
            last = lines[-1].split()
            assert int(last[3]) > 0, f"the map had no frame at the last step: {lines[-1]}"
            assert client.status()["frames"]["integrated"] > 0
            stop_service(client, service, log)
        finally:
            reap(service, log)


# The scene of tests/cli/test_cli_robot.sh and tests/service/test_service_self_filter.cpp.
ROBOT_SCENE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support", "robot_scene.json")
ROBOT_VOLUME = ["--resolution", "48", "--size-m", "1.44", "--min-corner-m", "-0.52,-0.72,-0.06", "--truncation-m",
                "0.08", "--merge", "average", "--forget-rate", "0", "--robot-margin-m", "0.03"]


@pytest.mark.skipif(not BINARY, reason="FORCEFIELD_BINARY is not set (CTest sets it)")
def test_python_client_sends_the_joint_state_and_the_service_masks_the_arm_as_fuse_does():
    """Client.send_frame(joints=...) to `serve --robot panda`: a frame without joints is refused
    (joint_state_mismatch), the frames with theirs give the volume of `fuse --robot panda`."""
    with tempfile.TemporaryDirectory(prefix="ff-pyrobot-") as work:
        runtime = os.path.join(work, "runtime")
        os.mkdir(runtime, 0o700)
        env = dict(os.environ, XDG_RUNTIME_DIR=runtime)
        os.environ["XDG_RUNTIME_DIR"] = runtime
        dataset_dir = os.path.join(work, "dataset")
        r = run(["render", "--scene", ROBOT_SCENE, "--out", dataset_dir, "--robot", "panda"], env)
        assert r.returncode == 0, r.stderr
        joints = {}
        with open(os.path.join(dataset_dir, "joints.txt")) as f:
            for line in f:
                if line.strip() and not line.startswith("#"):
                    v = [float(x) for x in line.split()]
                    joints[round(v[0], 6)] = v[1:]
        name = f"pyrobot-{os.getpid()}"
        service, log, client = start_service(work, name, ["--robot", "panda"] + ROBOT_VOLUME, env)
        try:
            dataset = read_tum_dataset(dataset_dir)
            cam = dataset.camera
            send_dataset_frame(client, dataset.frames[0], cam)  # no joint state: refused
            deadline = time.monotonic() + WAIT_S
            while "joint_state_mismatch" not in client.status()["frames"]["rejected"]:
                assert time.monotonic() < deadline, "the frame without joints was not refused"
                time.sleep(0.01)
            assert client.status()["frames"]["integrated"] == 0
            for i, frame in enumerate(dataset.frames):
                send_dataset_frame(client, frame, cam, joints=joints[round(frame.timestamp_s, 6)])
                wait_integrated(client, i + 1)
            status = client.status()
            assert status["self_filter"]["frames_masked"] == len(dataset.frames)
            assert status["frames"]["rejected"]["joint_state_mismatch"] == 1
            saved = os.path.join(work, "saved")
            client.save(saved)
            stop_service(client, service, log)
        finally:
            reap(service, log)
        filtered = os.path.join(work, "filtered")
        r = run(["fuse", "--dataset", dataset_dir, "--out", filtered, "--robot", "panda"] + ROBOT_VOLUME, env)
        assert r.returncode == 0, r.stderr
        plain = os.path.join(work, "plain")
        r = run(["fuse", "--dataset", dataset_dir, "--out", plain] + ROBOT_VOLUME[:-2], env)
        assert r.returncode == 0, r.stderr
        for array in ("tsdf.npy", "weight.npy"):
            served = np.load(os.path.join(saved, array))
            assert np.array_equal(served, np.load(os.path.join(filtered, array))), array
        assert not np.array_equal(np.load(os.path.join(saved, "tsdf.npy")), np.load(os.path.join(plain, "tsdf.npy")))
