"""Client against a fake service: the JSON of each request, replies, refusals, timeouts (and the
client staying usable after one), set registration, and frames on the ingest plane."""

import json
import os
import time

import numpy as np
import pytest
import zmq

import forcefield_client as ff
from conftest import needs_realtime
from fake_service import FakeControlServer


@pytest.fixture
def endpoints(tmp_path):
    return f"ipc://{tmp_path}/t.control", f"ipc://{tmp_path}/t.ingest"


def ok(**fields):
    return {"v": 1, "ok": True, **fields}


@pytest.fixture
def server(endpoints):
    servers = []

    def start(handler=lambda r: ok()):
        s = FakeControlServer(endpoints[0], handler)
        servers.append(s)
        return s

    yield start
    for s in servers:
        s.close()


@pytest.fixture
def client(endpoints):
    c = ff.Client(endpoint=endpoints[0], ingest=endpoints[1], timeout_ms=500)
    yield c
    c.close()


# -- endpoints -----------------------------------------------------------------------------------


def test_default_endpoints(monkeypatch):
    uid = os.getuid()
    monkeypatch.setenv("XDG_RUNTIME_DIR", "/run/user/1234")
    assert ff.default_endpoints() == ff.Endpoints("ipc:///run/user/1234/forcefield/default.ingest",
                                                  "ipc:///run/user/1234/forcefield/default.control",
                                                  f"/forcefield-{uid}-default")
    monkeypatch.delenv("XDG_RUNTIME_DIR")
    e = ff.default_endpoints("arm_2.left-a")
    assert e.ingest == f"ipc:///tmp/forcefield-{uid}/arm_2.left-a.ingest"
    assert e.control == f"ipc:///tmp/forcefield-{uid}/arm_2.left-a.control"
    assert e.segment == f"/forcefield-{uid}-arm_2.left-a"
    monkeypatch.setenv("XDG_RUNTIME_DIR", "")
    assert ff.runtime_dir() == f"/tmp/forcefield-{uid}"
    assert ff.default_endpoints("x" * 31).segment.endswith("x" * 31)
    for bad in ("", "x" * 32, "a b", "a/b", "ü"):
        with pytest.raises(ValueError, match=r"\[A-Za-z0-9_.-\]"):
            ff.default_endpoints(bad)
    with pytest.raises(TypeError):
        ff.default_endpoints(7)
    with pytest.raises(ValueError):
        ff.Client(name="a b")


def test_client_uses_the_default_endpoints(monkeypatch):
    monkeypatch.setenv("XDG_RUNTIME_DIR", "/run/user/77")
    c = ff.Client("svc")
    assert c.control_endpoint == "ipc:///run/user/77/forcefield/svc.control"
    assert c.ingest_endpoint == "ipc:///run/user/77/forcefield/svc.ingest"
    c.close()


# -- control plane -------------------------------------------------------------------------------


def test_requests_and_replies(server, client):
    replies = {
        "status": ok(service={"pid": 1, "name": "t", "uptime_s": 2.5}, frames={"received": 3}),
        "save": ok(dir="/data/v"),
    }
    s = server(lambda r: replies.get(r["op"], ok()))
    st = client.status()
    assert st == {"service": {"pid": 1, "name": "t", "uptime_s": 2.5}, "frames": {"received": 3}}
    assert client.save("/data/v") == "/data/v"
    client.reset()
    client.set_force_params(n=7, step=np.int64(2), sigma_samples=1, f_max=50.5)
    client.stop()
    assert s.requests == [
        {"v": 1, "op": "status"},
        {"v": 1, "op": "save", "dir": "/data/v"},
        {"v": 1, "op": "reset"},
        {"v": 1, "op": "set_force_params", "params": {"n": 7, "step": 2, "sigma_samples": 1.0, "f_max": 50.5}},
        {"v": 1, "op": "stop"},
    ]
    assert isinstance(s.requests[3]["params"]["n"], int)


def test_a_refusal_raises_service_error_with_the_sentence(server, client):
    server(lambda r: {"v": 1, "ok": False, "error": "params.n: must be odd"})
    with pytest.raises(ff.ServiceError, match="params.n: must be odd") as e:
        client.reset()
    assert e.value.sentence == "params.n: must be odd" and e.value.op == "reset"


@pytest.mark.parametrize("reply", [b"not json", b"[1, 2]", b'{"v": 2, "ok": true}', b'{"v": 1}',
                                   b'{"v": 1, "ok": "yes"}', b"\xff\xfe"])
def test_a_reply_that_is_not_version_1_is_a_protocol_error(server, client, reply):
    server(lambda r: reply)
    with pytest.raises(ff.ProtocolError):
        client.status()


def test_no_service_times_out_and_the_client_stays_usable(server, client, endpoints):
    t0 = time.monotonic()
    with pytest.raises(TimeoutError, match=f"no forcefield service answers at {endpoints[0]}"):
        client.status()
    assert 0.4 <= time.monotonic() - t0 < 2.0
    with pytest.raises(TimeoutError):
        client.reset()
    server(lambda r: ok(op_was=r["op"]))
    assert client.status() == {"op_was": "status"}
    assert client.request("reset") == {"op_was": "reset"}


def test_a_late_reply_does_not_answer_the_next_request(server, client):
    def slow_first(r):
        if r["op"] == "status":
            time.sleep(0.8)
        return ok(op_was=r["op"])

    server(slow_first)
    with pytest.raises(TimeoutError):
        client.status()
    time.sleep(0.5)
    assert client.request("reset") == {"op_was": "reset"}


def test_request_checks_before_sending(server, client):
    s = server()
    with pytest.raises(ValueError, match="n must be an odd integer 3 ... 15"):
        client.set_force_params(n=4)
    with pytest.raises(TypeError, match="n must be an integer"):
        client.set_force_params(n=7.0)
    with pytest.raises(TypeError, match="step must be an integer"):
        client.set_force_params(step=True)
    with pytest.raises(ValueError, match="unknown force parameter 'sigma'"):
        client.set_force_params(sigma=1.0)
    with pytest.raises(ValueError, match="f_max must be finite"):
        client.set_force_params(f_max=float("inf"))
    with pytest.raises(ValueError, match=r"min_observed_fraction must be a number in \(0, 1\]"):
        client.set_force_params(min_observed_fraction=0)
    with pytest.raises(ValueError, match="at least one"):
        client.set_force_params()
    with pytest.raises(ValueError, match="dir must be 1 ... 4096 bytes"):
        client.save("")
    with pytest.raises(ValueError, match="set name"):
        client.register_set("bad name", [[0, 0, 0]])
    with pytest.raises(ValueError, match=r"points_L must have shape \(N, 3\) with 1 <= N <= 64"):
        client.register_set("a", np.zeros((65, 3)))
    with pytest.raises(ValueError, match=r"points_L must have shape"):
        client.register_set("a", [0, 0, 0])
    with pytest.raises(ValueError, match=r"points_L\[1\] is 10.5 m"):
        client.register_set("a", [[0, 0, 0], [10.5, 0, 0]])
    with pytest.raises(ValueError, match="points_L must be finite"):
        client.register_set("a", [[0, 0, np.nan]])
    with pytest.raises(ValueError, match="T_L_R translation .* at most 10 m"):
        client.register_set("a", [[0, 0, 0]], T_L_R=((11, 0, 0), (0, 0, 0, 1)))
    with pytest.raises(TypeError, match="a RealtimeSet, or a set index and its generation"):
        client.unregister_set(3)
    assert s.requests == []  # nothing refused here reached the service


@needs_realtime
def test_register_and_unregister(server, client, segment):
    def handler(r):
        if r["op"] == "register_set":
            T = r.get("T_L_R", {"t": [0, 0, 0], "q": [0, 0, 0, 1]})
            segment.register(5, r["points_L"], generation=12, name=r["name"], pid=r["pid"], t_L_R=T["t"], q_L_R=T["q"])
            return ok(set=5, generation=12, segment=segment.name)
        return ok()

    s = server(handler)
    T_L_R = ff.matrix_from_tq((0, 0, 0.1), (0, 0, 0, 1))
    rt = client.register_set("link7", [[0, 0, 0.1], [0, 0.05, 0.1]], T_L_R=T_L_R)
    req = s.requests[0]
    assert req == {"v": 1, "op": "register_set", "name": "link7", "points_L": [[0, 0, 0.1], [0, 0.05, 0.1]],
                   "pid": os.getpid(), "T_L_R": {"t": [0, 0, 0.1], "q": [0, 0, 0, 1]}}
    assert (rt.set_index, rt.generation, rt.name, rt.owner_pid, rt.point_count) == (5, 12, "link7", os.getpid(), 2)
    assert np.allclose(rt.T_L_R, T_L_R)
    assert rt.write_pose(np.eye(4)) == 1
    rt.unregister()
    assert s.requests[-1] == {"v": 1, "op": "unregister_set", "set": 5, "generation": 12}
    assert rt.closed
    client.unregister_set(5, 12)
    assert s.requests[-1] == {"v": 1, "op": "unregister_set", "set": 5, "generation": 12}
    # Without T_L_R the field is left out (the service's default: identity).
    client.register_set("l", [[0, 0, 0]])
    assert "T_L_R" not in s.requests[-1]


def test_a_register_reply_without_its_fields_is_a_protocol_error(server, client):
    server(lambda r: ok(set=1))
    with pytest.raises(ff.ProtocolError, match="lacks set, generation or segment"):
        client.register_set("a", [[0, 0, 0]])


# -- ingest plane --------------------------------------------------------------------------------


def test_send_frame_without_a_service_returns_false_at_once(client):
    t0 = time.monotonic()
    assert client.send_frame(np.zeros((4, 4), np.uint16), T_W_C=np.eye(4), intrinsics=(1, 1, 2, 2),
                             depth_scale=1000) is False
    assert time.monotonic() - t0 < 0.5


def test_send_frame_delivers_one_message_per_frame(client, endpoints):
    ctx = zmq.Context.instance()
    pull = ctx.socket(zmq.PULL)
    pull.bind(endpoints[1])
    try:
        depth = np.arange(12, dtype=np.float32).reshape(3, 4)
        deadline = time.monotonic() + 5
        while not client.send_frame(depth, T_W_C=np.eye(4), intrinsics=(1, 1, 2, 1), stamp_ns=42):
            assert time.monotonic() < deadline, "the PUSH socket never connected"
            time.sleep(0.01)
        assert client.send_frame(depth, T_W_C=np.eye(4), intrinsics=(1, 1, 2, 1), stamp_ns=43)
        assert pull.poll(5000)
        first = pull.recv(copy=True)
        second = pull.recv(copy=True)
        h1, h2 = ff.decode_frame_header(first), ff.decode_frame_header(second)
        assert (h1["stamp_ns"], h2["stamp_ns"]) == (42, 43)
        assert h2["frame_seq"] == h1["frame_seq"] + 1 and h1["frame_seq"] >= 1
        assert (h1["width"], h1["height"], h1["encoding"]) == (4, 3, ff.ENCODING_32FC1)
        assert np.array_equal(np.frombuffer(first[160:], "<f4").reshape(3, 4), depth)
        with pytest.raises(TypeError, match="dtype uint16"):
            client.send_frame(depth.astype(np.float64), T_W_C=np.eye(4), intrinsics=(1, 1, 2, 1))
    finally:
        pull.close(linger=0)


def test_send_frame_does_not_block_when_the_service_falls_behind(client, endpoints):
    ctx = zmq.Context.instance()
    pull = ctx.socket(zmq.PULL)
    pull.setsockopt(zmq.RCVHWM, 1)
    pull.bind(endpoints[1])  # and never reads
    try:
        depth = np.zeros((512, 1024), np.uint16)  # 1 MiB
        kw = dict(T_W_C=np.eye(4), intrinsics=(500, 500, 512, 256), depth_scale=1000)
        deadline = time.monotonic() + 5
        while not client.send_frame(depth, **kw):  # wait for the connection
            assert time.monotonic() < deadline
            time.sleep(0.01)
        t0 = time.monotonic()
        results = [client.send_frame(depth, **kw) for _ in range(200)]
        assert time.monotonic() - t0 < 5
        assert results.count(False) > 0 and results.count(True) < 50
    finally:
        pull.close(linger=0)
