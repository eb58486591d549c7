"""The control and ingest planes of a forcefield service over ZeroMQ (docs/protocol.md)."""

import json
import math
import numbers
import os
import time

import numpy as np
import zmq

from . import _layout as L
from .endpoints import check_service_name, default_endpoints
from .frame import encode_frame
from .realtime import RealtimeSet
from .transforms import pose_to_tq


class ServiceError(RuntimeError):
    """The service refused a request ({"ok": false}); `sentence` is its reason, naming the field."""

    def __init__(self, op, sentence):
        super().__init__(f"{op}: the service refused the request: {sentence}")
        self.op = op
        self.sentence = sentence


class ProtocolError(RuntimeError):
    """The service's reply is not a version-1 reply (not JSON, no "ok", another "v")."""


# set_force_params: name -> (kind, check, the doc's wording of the range)
_FORCE_PARAMS = {
    "n": ("int", lambda v: 3 <= v <= 15 and v % 2 == 1, "an odd integer 3 ... 15"),
    "step": ("int", lambda v: 1 <= v <= 64, "an integer 1 ... 64"),
    "sigma_samples": ("real", lambda v: 0 < v <= 15, "a number in (0, 15] (samples)"),
    "min_observed_fraction": ("real", lambda v: 0 < v <= 1, "a number in (0, 1]"),
    "f_max": ("real", lambda v: 0 < v <= 1e6, "a number in (0, 1e6] (1/m)"),
}


def _json_int(value, what):
    if isinstance(value, bool) or not isinstance(value, (numbers.Integral, np.integer)):
        raise TypeError(f"{what} must be an integer, got {type(value).__name__} {value!r}")
    return int(value)


def _json_real(value, what):
    if isinstance(value, bool) or not isinstance(value, (numbers.Real, np.floating, np.integer)):
        raise TypeError(f"{what} must be a number, got {type(value).__name__} {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{what} must be finite, got {v!r}")
    return v


class Client:
    """A connection to the forcefield service named `name`.

    name        the service's name (default "default"): its endpoints are default_endpoints(name).
    endpoint    the control endpoint instead (ipc://PATH or tcp://127.0.0.1:PORT).
    ingest      the ingest endpoint instead.
    timeout_ms  how long a control request waits for its reply, milliseconds.

    Control requests go through a ZeroMQ REQ socket, one at a time (a Client is not thread-safe:
    use one per thread). Depth frames go through a PUSH socket, created on the first send_frame.
    Nothing connects before the first use; a Client is usable without a running service until
    a request times out (TimeoutError), after which it is still usable.
    """

    def __init__(self, name="default", endpoint=None, ingest=None, timeout_ms=2000, max_queued_frames=2):
        check_service_name(name, "service name")
        defaults = default_endpoints(name)
        self.name = name
        self.control_endpoint = endpoint or defaults.control
        self.ingest_endpoint = ingest or defaults.ingest
        self.timeout_ms = int(timeout_ms)
        if self.timeout_ms <= 0:
            raise ValueError(f"timeout_ms must be > 0, got {timeout_ms!r}")
        self.max_queued_frames = int(max_queued_frames)
        self._ctx = zmq.Context.instance()
        self._req = None
        self._push = None
        self._frame_seq = 0
        self._sets = []

    # -- control plane -------------------------------------------------------------------------

    def _request_socket(self):
        if self._req is None:
            s = self._ctx.socket(zmq.REQ)
            s.setsockopt(zmq.LINGER, 0)
            s.connect(self.control_endpoint)
            self._req = s
        return self._req

    def _drop_request_socket(self):
        if self._req is not None:
            self._req.close(linger=0)
            self._req = None

    def request(self, op, **fields):
        """Sends {"v": 1, "op": op, **fields} and returns the reply's fields (without v and ok).

        Raises TimeoutError if no reply comes within timeout_ms (the socket is then recreated, so
        the client stays usable), ServiceError with the service's sentence for {"ok": false}, and
        ProtocolError for a reply that is not a version-1 JSON object.
        """
        body = json.dumps({"v": L.CONTROL_VERSION, "op": op, **fields}, allow_nan=False, separators=(",", ":"))
        data = body.encode("utf-8")
        if len(data) > L.MAX_CONTROL_REQUEST_BYTES:
            raise ValueError(f"{op}: the request is {len(data)} bytes; the service takes at most "
                             f"{L.MAX_CONTROL_REQUEST_BYTES}")
        sock = self._request_socket()
        deadline = time.monotonic() + self.timeout_ms / 1000.0

        def left_ms():
            return max(0, int((deadline - time.monotonic()) * 1000))

        try:
            if not sock.poll(left_ms(), zmq.POLLOUT):
                raise TimeoutError
            sock.send(data, zmq.NOBLOCK)
            if not sock.poll(left_ms(), zmq.POLLIN):
                raise TimeoutError
            raw = sock.recv(zmq.NOBLOCK)
        except (TimeoutError, zmq.Again):
            self._drop_request_socket()
            raise TimeoutError(f"{op}: no forcefield service answers at {self.control_endpoint} "
                               f"(no reply within {self.timeout_ms} ms); is `forcefield serve --name {self.name}` "
                               "running?") from None
        except zmq.ZMQError:
            self._drop_request_socket()
            raise
        try:
            reply = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as e:
            raise ProtocolError(f"{op}: the reply is not JSON: {e}") from None
        if not isinstance(reply, dict) or reply.get("v") != L.CONTROL_VERSION or not isinstance(reply.get("ok"), bool):
            raise ProtocolError(f"{op}: the reply is not a version-1 reply: {raw[:200]!r}")
        if not reply["ok"]:
            raise ServiceError(op, str(reply.get("error", "(no reason given)")))
        return {k: v for k, v in reply.items() if k not in ("v", "ok")}

    def status(self):
        """The service's statistics as a dict: service, endpoints, segment, frames, integration_ms,
        query_us, map, volume, force_params, sets, control (docs/protocol.md, "Replies")."""
        return self.request("status")

    def save(self, dir):
        """Asks the service to write the volume to folder `dir` (on the service's host), atomically,
        in `forcefield fuse`'s output format. Returns the folder written."""
        if not isinstance(dir, (str, os.PathLike)):
            raise TypeError(f"dir must be a path (str), got {type(dir).__name__}")
        d = os.fspath(dir)
        if not 1 <= len(d.encode("utf-8")) <= L.MAX_SAVE_DIR_BYTES or "\0" in d:
            raise ValueError(f"dir must be 1 ... {L.MAX_SAVE_DIR_BYTES} bytes without NUL, got {d!r}")
        return self.request("save", dir=d).get("dir", d)

    def reset(self):
        """Empties the service's volume."""
        self.request("reset")

    def stop(self):
        """Asks the service to shut down cleanly."""
        self.request("stop")

    def set_force_params(self, **params):
        """Changes force parameters of the next queries; any of n (odd int 3 ... 15), step (int
        1 ... 64), sigma_samples ((0, 15], samples), min_observed_fraction ((0, 1]), f_max
        ((0, 1e6], 1/m) — the names of ForceParams, docs/forces.md. Checked here too: TypeError
        for a wrong type (integers must be ints, not 7.0), ValueError for an unknown name or a value
        out of range."""
        if not params:
            raise ValueError("set_force_params needs at least one of " + ", ".join(_FORCE_PARAMS))
        out = {}
        for key, value in params.items():
            if key not in _FORCE_PARAMS:
                raise ValueError(f"unknown force parameter {key!r}; known: {', '.join(_FORCE_PARAMS)}")
            kind, ok, form = _FORCE_PARAMS[key]
            v = _json_int(value, key) if kind == "int" else _json_real(value, key)
            if not ok(v):
                raise ValueError(f"{key} must be {form}, got {v!r}")
            out[key] = v
        self.request("set_force_params", params=out)

    def register_set(self, name, points_L, T_L_R=None):
        """Registers a control-point set and returns its RealtimeSet (the shm channel to it).

        name      1 ... 31 characters of [A-Za-z0-9_.-].
        points_L  (N, 3) array-like, 1 <= N <= 64: the control points in the link frame L, metres,
                  finite, |p| <= 10 m.
        T_L_R     the wrench's reference frame R in L: a 4x4 rigid transform or (t, q); |t| <= 10 m
                  (default identity: the wrench about L's origin in L's axes).

        The request carries this process's pid, so the service frees the set if the process dies.
        """
        check_service_name(name, "set name")
        try:
            p = np.asarray(points_L, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError("points_L must be an (N, 3) array of numbers (metres, link frame L)") from None
        if p.ndim != 2 or p.shape[1] != 3 or not 1 <= p.shape[0] <= L.MAX_SET_POINTS:
            raise ValueError(f"points_L must have shape (N, 3) with 1 <= N <= {L.MAX_SET_POINTS}, got shape {p.shape}")
        if not np.all(np.isfinite(p)):
            raise ValueError("points_L must be finite")
        norms = np.linalg.norm(p, axis=1)
        if np.any(norms > L.MAX_POINT_NORM_M):
            i = int(np.argmax(norms))
            raise ValueError(f"points_L[{i}] is {norms[i]:.6g} m from L's origin; at most {L.MAX_POINT_NORM_M:g} m")
        fields = {"name": name, "points_L": p.tolist(), "pid": os.getpid()}
        if T_L_R is not None:
            t, q = pose_to_tq(T_L_R, "T_L_R", L.MAX_T_L_R_NORM_M)
            fields["T_L_R"] = {"t": list(t), "q": list(q)}
        reply = self.request("register_set", **fields)
        try:
            set_index, generation, segment = int(reply["set"]), int(reply["generation"]), str(reply["segment"])
        except (KeyError, TypeError, ValueError):
            raise ProtocolError(f"register_set: the reply lacks set, generation or segment: {reply!r}") from None
        rt = RealtimeSet(segment, set_index, generation, client=self)
        self._sets.append(rt)
        return rt

    def unregister_set(self, set_or_index, generation=None):
        """Frees a set slot: pass the RealtimeSet (which is then closed), or its set index and
        generation. The service frees it only if the generation still matches."""
        rt = None
        if isinstance(set_or_index, RealtimeSet):
            rt = set_or_index
            index, gen = rt.set_index, rt.generation
        else:
            if generation is None:
                raise TypeError("unregister_set needs a RealtimeSet, or a set index and its generation")
            index, gen = _json_int(set_or_index, "set"), _json_int(generation, "generation")
        self.request("unregister_set", set=index, generation=gen)
        if rt is not None:
            rt.close()
            if rt in self._sets:
                self._sets.remove(rt)

    # -- ingest plane --------------------------------------------------------------------------

    def _push_socket(self):
        if self._push is None:
            s = self._ctx.socket(zmq.PUSH)
            s.setsockopt(zmq.SNDHWM, max(1, self.max_queued_frames))
            s.setsockopt(zmq.IMMEDIATE, 1)  # queue only to a connected service, never to nobody
            s.setsockopt(zmq.LINGER, 0)
            s.connect(self.ingest_endpoint)
            self._push = s
        return self._push

    def open_ingest(self):
        """Creates and connects the ingest socket now, rather than at the first send_frame. The
        connection completes in the background; a frame sent before it has (a millisecond or so
        on ipc) is not queued and send_frame returns False, so call this early."""
        self._push_socket()

    def send_frame(self, depth, **frame):
        """Sends one depth frame to the ingest plane without blocking.

        Takes the arguments of encode_frame (depth, T_W_C=..., K= or intrinsics=..., depth_scale,
        stamp_ns, camera_id, min/max_depth_m, joints); frame_seq defaults to this client's counter.
        Returns True when the frame was queued, False when it was not: the service is not keeping
        up (max_queued_frames frames already wait) or not connected. A frame is validated first;
        invalid input raises as encode_frame does.
        """
        if frame.get("frame_seq") is None:
            self._frame_seq += 1
            frame["frame_seq"] = self._frame_seq
        message = encode_frame(depth, **frame)
        try:
            self._push_socket().send(message, zmq.NOBLOCK, copy=False)
        except zmq.Again:
            return False
        return True

    # -- lifetime ------------------------------------------------------------------------------

    def close(self, linger_ms=200):
        """Closes the sockets and the RealtimeSets this client made (their registrations stay; the
        service frees them when this process exits). Queued frames get linger_ms to leave."""
        for rt in self._sets:
            rt.close()
        self._sets.clear()
        self._drop_request_socket()
        if self._push is not None:
            self._push.close(linger=linger_ms)
            self._push = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close(linger_ms=0)
        except Exception:
            pass
