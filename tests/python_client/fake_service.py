"""The service's side of the real-time plane, for tests: a segment made by following
docs/protocol.md, set slots, a result writer and a pose reader.

The seqlock code here is written apart from forcefield_client.realtime on purpose (a bug shared
by both would otherwise pass): offsets are spelled out from the doc's tables, and the writer
stores the payload in pieces so that a reader that does not re-check seq would see torn records.
"""

import mmap
import os
import struct
import time
import uuid

SET_BYTES = 8192
SETS_OFFSET = 256
POSE_CH = 1664
RESULT_CH = 1856
POSE_P = 72
RESULT_P = 2672


def now_ns():
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


class FakeSegment:
    """A /dev/shm segment laid out as docs/protocol.md's real-time plane, version 1."""

    # Tests that are not about staleness read their results with a generous bound, so that a busy
    # machine does not make them stale; the tests of staleness set the doc's default (20 ms).
    TEST_STALE_AFTER_NS = 10_000_000_000

    def __init__(self, max_sets=16, name=None, create=True, stale_after_ns=TEST_STALE_AFTER_NS):
        self.name = name or f"/ffpytest-{os.getpid()}-{uuid.uuid4().hex[:12]}"
        self.path = "/dev/shm/" + self.name[1:]
        self.max_sets = max_sets
        self.size = 256 + max_sets * SET_BYTES
        if create:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o600)
            os.ftruncate(fd, self.size)
        else:
            fd = os.open(self.path, os.O_RDWR)
        self.mm = mmap.mmap(fd, self.size, mmap.MAP_SHARED, mmap.PROT_READ | mmap.PROT_WRITE)
        os.close(fd)
        self.q = memoryview(self.mm).cast("Q")
        if create:
            struct.pack_into("<4sHHII", self.mm, 0, b"FFRT", 1, 256, max_sets, 64)
            struct.pack_into("<QQQ", self.mm, 16, self.size, SET_BYTES, SETS_OFFSET)
            struct.pack_into("<II", self.mm, 40, os.getpid(), 1)       # pid, serving
            struct.pack_into("<q", self.mm, 48, now_ns())               # heartbeat
            struct.pack_into("<q", self.mm, 64, stale_after_ns)

    @classmethod
    def attach(cls, name, max_sets=16):
        return cls(max_sets=max_sets, name=name, create=False)

    # -- header ----------------------------------------------------------------------------------
    def heartbeat(self, t_ns=None):
        struct.pack_into("<q", self.mm, 48, now_ns() if t_ns is None else t_ns)

    def set_state(self, state):
        struct.pack_into("<I", self.mm, 44, state)

    def set_stale_after_ns(self, ns):
        struct.pack_into("<q", self.mm, 64, ns)

    def doorbell(self):
        return struct.unpack_from("<I", self.mm, 56)[0]

    def set_sleeping(self, v):
        struct.pack_into("<I", self.mm, 60, v)

    def poke(self, offset, fmt, *values):
        struct.pack_into(fmt, self.mm, offset, *values)

    # -- slots -----------------------------------------------------------------------------------
    def slot(self, s):
        return SETS_OFFSET + s * SET_BYTES

    def register(self, s, points_L, generation=1, name="link", t_L_R=(0, 0, 0), q_L_R=(0, 0, 0, 1), pid=0):
        base = self.slot(s)
        self.mm[base: base + SET_BYTES] = bytes(SET_BYTES)
        struct.pack_into("<IIII", self.mm, base, 0, len(points_L), generation, pid)
        struct.pack_into("32s", self.mm, base + 16, name.encode())
        struct.pack_into("<3d", self.mm, base + 64, *t_L_R)
        struct.pack_into("<4d", self.mm, base + 88, *q_L_R)
        for i, p in enumerate(points_L):
            struct.pack_into("<3d", self.mm, base + 128 + 24 * i, *p)
        struct.pack_into("<I", self.mm, base, 1)  # active, last
        return generation

    def free(self, s):
        struct.pack_into("<I", self.mm, self.slot(s), 0)

    def set_generation(self, s, generation):
        struct.pack_into("<I", self.mm, self.slot(s) + 8, generation)

    # -- seqlock, the service's side -------------------------------------------------------------
    def _ch(self, s, channel):
        return self.slot(s) + channel

    def write_result(self, s, pose_seq, pose_stamp_ns, generation=1, point_count=1, flags=0, n_cp=1,
                     force_R=(0, 0, 0), torque_R=(0, 0, 0), wrench_scale=1.0, points=None, map_frames=0,
                     map_stamp_ns=-(1 << 63), computed_ns=None, stop_after=None):
        """Publishes one result record; points = [(force_W (3), distance_m, status, observed)].
        stop_after="odd_seq" / "half_payload" returns early, as a writer killed there would."""
        ch = self._ch(s, RESULT_CH)
        k = self.q[ch // 8] + 1
        slot = k % 2
        seq_off = ch + 16 + slot * (8 + RESULT_P)
        pay = seq_off + 8
        self.q[seq_off // 8] = 2 * k - 1
        if stop_after == "odd_seq":
            return k
        struct.pack_into("<QqqQqIIII", self.mm, pay, pose_seq, pose_stamp_ns,
                         now_ns() if computed_ns is None else computed_ns, map_frames, map_stamp_ns,
                         generation, point_count, flags, n_cp)
        if stop_after == "half_payload":
            return k
        struct.pack_into("<3d3dd", self.mm, pay + 56, *force_R, *torque_R, wrench_scale)
        for i, (f, d, st, obs) in enumerate(points or []):
            struct.pack_into("<3ddII", self.mm, pay + 112 + 40 * i, *f, d, st, obs)
        self.q[seq_off // 8] = 2 * k
        self.q[ch // 8] = k
        return k

    def read_pose(self, s, with_record=False, before_copy=None):
        """The newest pose record: (pose_seq, stamp_ns, t_W_L, q_W_L), or None; with_record: also
        the record number k it was published as."""
        ch = self._ch(s, POSE_CH)
        for _ in range(100):
            k = self.q[ch // 8]
            if k == 0:
                return None
            seq_off = ch + 16 + (k % 2) * (8 + POSE_P)
            if self.q[seq_off // 8] != 2 * k:
                continue
            if before_copy is not None:
                before_copy()
            raw = bytes(self.mm[seq_off + 8: seq_off + 8 + POSE_P])
            if self.q[seq_off // 8] == 2 * k:
                v = struct.unpack("<Qq3d4d", raw)
                out = (v[0], v[1], v[2:5], v[5:9])
                return (k,) + out if with_record else out
        raise RuntimeError("pose channel busy")

    def pose_published(self, s):
        return self.q[self._ch(s, POSE_CH) // 8]

    def close(self, unlink=True):
        self.q.release()
        self.mm.close()
        if unlink:
            try:
                os.unlink(self.path)
            except FileNotFoundError:
                pass


def consistent_record_fields(k, n_points):
    """What the stress writer stores in record k: every field derived from k, so a torn copy
    shows as fields of different k."""
    return dict(pose_seq=k, pose_stamp_ns=now_ns(), generation=1, point_count=n_points, n_cp=k % 1000,
                force_R=(k, k + 0.5, -k), torque_R=(2 * k, 0, 1), wrench_scale=1.0, map_frames=k,
                points=[((k + i, -k, i), float(k), i, k & 0xFFFF) for i in range(n_points)])


def stress_writer(name, set_index, n_records, n_points, started):
    """Child process: publishes records 1 ... n_records as fast as it can, each consistent."""
    seg = FakeSegment.attach(name)
    started.set()
    for k in range(1, n_records + 1):
        seg.write_result(set_index, **consistent_record_fields(k, n_points))
    seg.close(unlink=False)


def killed_writer(name, set_index, n_points, complete, stop_after):
    """Child process: publishes `complete` records, starts one more and dies by SIGKILL in it."""
    import signal
    seg = FakeSegment.attach(name)
    for k in range(1, complete + 1):
        seg.write_result(set_index, **consistent_record_fields(k, n_points))
    seg.write_result(set_index, **consistent_record_fields(complete + 1, n_points), stop_after=stop_after)
    os.kill(os.getpid(), signal.SIGKILL)


def pose_writer(name, set_index, generation, n_poses, started):
    """Child process: RealtimeSet.write_pose as fast as it can; pose k has t_W_L = (k, 2k, -k)
    and stamp_ns = 10 k, so a torn record shows."""
    import numpy as np
    from forcefield_client import RealtimeSet
    with RealtimeSet(name, set_index, generation) as rt:
        started.set()
        q = (0.0, 0.0, 0.0, 1.0)
        for k in range(1, n_poses + 1):
            assert rt.write_pose(((float(k), 2.0 * k, -float(k)), q), stamp_ns=10 * k, wake=False) == k


class FakeControlServer:
    """A ZeroMQ REP socket answering the control plane from a thread: handler(request dict) ->
    reply dict (or bytes, sent as they are). Records every request."""

    def __init__(self, endpoint, handler):
        import threading
        import zmq
        self.endpoint = endpoint
        self.handler = handler
        self.requests = []
        self._ctx = zmq.Context.instance()
        self._sock = self._ctx.socket(zmq.REP)
        self._sock.setsockopt(zmq.LINGER, 0)
        self._sock.bind(endpoint)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        import json
        import zmq
        while not self._stop.is_set():
            if not self._sock.poll(20, zmq.POLLIN):
                continue
            raw = self._sock.recv()
            request = json.loads(raw)
            self.requests.append(request)
            reply = self.handler(request)
            self._sock.send(reply if isinstance(reply, bytes) else json.dumps(reply).encode())

    def close(self):
        self._stop.set()
        self._thread.join(5)
        self._sock.close(linger=0)
