"""The real-time plane: poses in, forces out, through POSIX shared memory (docs/protocol.md).

A RealtimeSet maps the service's segment (`/dev/shm/<name>`) and talks to one set slot through
two double-buffered seqlocks: it is the single writer of the slot's pose channel and a reader of
its result channel.

Memory ordering, and why this is pure Python only on x86-64
-----------------------------------------------------------
The protocol needs atomic 8-byte stores and loads of the seq and published words, and release /
acquire ordering around the payload. Python has no atomics. What this module relies on instead:

* every seq / published word is stored and loaded as one element of a `memoryview.cast("Q")` of
  the mapping. CPython packs and unpacks such an element with an 8-byte memcpy of constant size,
  which compilers emit as a single aligned `mov`; on x86-64 an aligned 8-byte access is atomic.
  That is what happens in practice, not something CPython promises;
* x86-64 is TSO: stores become visible in program order and loads are not reordered with other
  loads, so plain stores and loads already have the release and acquire semantics the seqlock
  needs (the one reordering x86 allows, a later load passing an earlier store, matters only for
  the doorbell, below). CPython executes each store in its own interpreter step, so the C
  compiler cannot reorder them either.

On other architectures (AArch64 is weakly ordered) a Python program cannot issue the fences, so
RealtimeSet refuses to open there rather than risk torn poses (use the C++ client).

The doorbell
------------
After publishing a pose the protocol asks for an atomic, sequentially consistent `doorbell += 1`
and, if `service_sleeping` reads 1, `futex(FUTEX_WAKE)`. Python has no atomic read-modify-write.
This module calls `__atomic_fetch_add_4` of GCC's libatomic (libatomic.so.1, Debian package
libatomic1, installed with gcc) through ctypes: on x86-64 that function is one `lock xadd`, a
real atomic add and a full barrier, so the protocol is followed exactly. The wake-up is the
`futex` system call through libc's `syscall()` (SYS_futex = 202 on x86-64).

Without libatomic the add is a plain load and store: two Python clients ringing at the same
instant can lose an increment, and the store may still sit in the store buffer when
`service_sleeping` is read. To keep the lost wake-up harmless this module then calls FUTEX_WAKE
after every pose whatever `service_sleeping` says (a system call that never blocks); in the rare
interleavings that remain the service still finds the pose at the end of its longest sleep
(`--rt-max-sleep-us`, default 1000 us). `doorbell_mode()` tells which mode is in use.
"""

import ctypes
import ctypes.util
import mmap
import os
import platform
import struct
import sys
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from . import _layout as L
from .transforms import matrix_from_tq, pose_to_tq

INT64_MIN = -(1 << 63)

#: Reader attempts before a read reports `busy` (the C++ client's number). Exhausting them needs
#: the writer to publish two records during one copy.
SEQLOCK_READ_TRIES = 8

_FUTEX_WAIT = 0
_FUTEX_WAKE = 1
_SYS_FUTEX_X86_64 = 202
_ATOMIC_SEQ_CST = 5


def _monotonic_ns():
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def realtime_supported():
    """True where this module can speak the real-time plane: 64-bit little-endian x86-64 Linux."""
    return (sys.platform.startswith("linux") and platform.machine() in ("x86_64", "AMD64")
            and sys.maxsize > 2**32 and sys.byteorder == "little")


def _require_realtime_support():
    if not realtime_supported():
        raise RuntimeError(
            f"the Python real-time client runs on x86-64 Linux only (this is {platform.machine()} {sys.platform}): "
            "Python cannot issue the memory fences the seqlock needs on weakly ordered CPUs; use the C++ client")


class SegmentLayoutError(ValueError):
    """The segment is not a version-1 forcefield segment: a header field differs from the doc's."""


class SetGoneError(RuntimeError):
    """The set slot is not (or no longer) active with the expected generation."""


# ---------------------------------------------------------------------------------------------
# System calls: the doorbell's atomic add and the futex.

_libc = None
_libatomic = None
_libatomic_tried = False


def _get_libc():
    global _libc
    if _libc is None:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.syscall.restype = ctypes.c_long
        _libc = libc
    return _libc


def _get_libatomic():
    global _libatomic, _libatomic_tried
    if not _libatomic_tried:
        _libatomic_tried = True
        for name in ("libatomic.so.1", ctypes.util.find_library("atomic")):
            if not name:
                continue
            try:
                lib = ctypes.CDLL(name)
                fn = lib.__atomic_fetch_add_4
            except (OSError, AttributeError):
                continue
            fn.argtypes = [ctypes.c_void_p, ctypes.c_uint32, ctypes.c_int]
            fn.restype = ctypes.c_uint32
            _libatomic = fn
            break
    return _libatomic


def doorbell_mode():
    """How write_pose rings the doorbell here: "atomic" (libatomic's lock xadd, the protocol
    exactly) or "plain" (load + store and an unconditional FUTEX_WAKE; see the module docstring)."""
    return "atomic" if _get_libatomic() is not None else "plain"


def futex_wake(address, count=1):
    """FUTEX_WAKE on the 32-bit word at `address` (shared, not FUTEX_PRIVATE: the waiter is another
    process). Returns the number of waiters woken. x86-64 only (SYS_futex = 202)."""
    _require_realtime_support()
    r = _get_libc().syscall(ctypes.c_long(_SYS_FUTEX_X86_64), ctypes.c_void_p(address), ctypes.c_int(_FUTEX_WAKE),
                            ctypes.c_int(count), None, None, ctypes.c_int(0))
    if r < 0:
        e = ctypes.get_errno()
        raise OSError(e, f"futex(FUTEX_WAKE): {os.strerror(e)}")
    return int(r)


def futex_wait(address, expected, timeout_s):
    """FUTEX_WAIT on the 32-bit word at `address` while it holds `expected`, at most timeout_s.

    Returns "woken", "changed" (the word did not hold `expected`: EAGAIN), "timeout" or
    "interrupted". For tests and tools that play the service's part; x86-64 only.
    """
    _require_realtime_support()

    class _Timespec(ctypes.Structure):
        _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]

    ts = _Timespec(int(timeout_s), int((timeout_s - int(timeout_s)) * 1e9))
    r = _get_libc().syscall(ctypes.c_long(_SYS_FUTEX_X86_64), ctypes.c_void_p(address), ctypes.c_int(_FUTEX_WAIT),
                            ctypes.c_uint32(expected), ctypes.byref(ts), None, ctypes.c_int(0))
    if r == 0:
        return "woken"
    e = ctypes.get_errno()
    return {11: "changed", 110: "timeout", 4: "interrupted"}.get(e, f"errno {e}")


# ---------------------------------------------------------------------------------------------
# The segment and its channels.


def shm_path(segment_name):
    """The file of a POSIX shared-memory name: "/forcefield-1000-default" -> /dev/shm/forcefield-1000-default."""
    if not isinstance(segment_name, str) or not segment_name.startswith("/") or "/" in segment_name[1:] \
            or len(segment_name) < 2 or "\0" in segment_name:
        raise ValueError(f"segment name must be '/' followed by a name without '/', got {segment_name!r}")
    return "/dev/shm/" + segment_name[1:]


class _Segment:
    """One mapping of a real-time segment, its header checked against docs/protocol.md."""

    def __init__(self, segment_name):
        _require_realtime_support()
        self.name = segment_name
        path = shm_path(segment_name)
        fd = os.open(path, os.O_RDWR | getattr(os, "O_CLOEXEC", 0))
        try:
            size = os.fstat(fd).st_size
            if size < L.SEGMENT_HEADER_BYTES:
                raise SegmentLayoutError(f"segment {segment_name} is {size} bytes, shorter than its "
                                         f"{L.SEGMENT_HEADER_BYTES}-byte header")
            self._mm = mmap.mmap(fd, size, mmap.MAP_SHARED, mmap.PROT_READ | mmap.PROT_WRITE)
        finally:
            os.close(fd)
        try:
            self._check_header(size)
        except BaseException:
            self._mm.close()
            raise
        self.size = L.SEGMENT_HEADER_BYTES + self.max_sets * L.SEGMENT_SET_BYTES
        self._mv = memoryview(self._mm)[: self.size]
        self.u64 = self._mv.cast("Q")
        self.i64 = self._mv.cast("q")
        self.u32 = self._mv.cast("I")
        self._ctypes_view = (ctypes.c_char * self.size).from_buffer(self._mm)
        self.base_address = ctypes.addressof(self._ctypes_view)

    def _check_header(self, file_size):
        h = self._mm[: L.SEGMENT_HEADER_BYTES]

        def field(what, fmt, offset, expected):
            got = struct.unpack_from(fmt, h, offset)[0]
            if got != expected:
                raise SegmentLayoutError(f"segment {self.name}: {what} is {got!r}, this client speaks {expected!r} "
                                         "(docs/protocol.md, real-time plane version 1)")
            return got

        field("magic", "4s", L.HDR_MAGIC, L.SEGMENT_MAGIC)
        field("version", "<H", L.HDR_VERSION, L.SEGMENT_VERSION)
        field("header_bytes", "<H", L.HDR_HEADER_BYTES, L.SEGMENT_HEADER_BYTES)
        field("set_bytes", "<Q", L.HDR_SET_BYTES, L.SEGMENT_SET_BYTES)
        field("sets_offset", "<Q", L.HDR_SETS_OFFSET, L.SEGMENT_SETS_OFFSET)
        field("max_points", "<I", L.HDR_MAX_POINTS, L.SEGMENT_MAX_POINTS)
        max_sets = struct.unpack_from("<I", h, L.HDR_MAX_SETS)[0]
        if not 1 <= max_sets <= 4096:
            raise SegmentLayoutError(f"segment {self.name}: max_sets is {max_sets}, not in 1 ... 4096")
        field("segment_bytes", "<Q", L.HDR_SEGMENT_BYTES, L.SEGMENT_HEADER_BYTES + max_sets * L.SEGMENT_SET_BYTES)
        if file_size < L.SEGMENT_HEADER_BYTES + max_sets * L.SEGMENT_SET_BYTES:
            raise SegmentLayoutError(f"segment {self.name}: the file is {file_size} bytes, its header says "
                                     f"{L.SEGMENT_HEADER_BYTES + max_sets * L.SEGMENT_SET_BYTES}")
        self.max_sets = max_sets

    # Atomic words (see the module docstring): one element of a cast memoryview each.
    def load_u64(self, offset):
        return self.u64[offset >> 3]

    def store_u64(self, offset, value):
        self.u64[offset >> 3] = value

    def load_i64(self, offset):
        return self.i64[offset >> 3]

    def load_u32(self, offset):
        return self.u32[offset >> 2]

    def store_u32(self, offset, value):
        self.u32[offset >> 2] = value

    def copy(self, offset, nbytes):
        return bytes(self._mv[offset: offset + nbytes])

    def ring_doorbell(self, wake=True):
        """doorbell += 1, then FUTEX_WAKE if the service sleeps (see the module docstring)."""
        address = self.base_address + L.HDR_DOORBELL
        fetch_add = _get_libatomic()
        if fetch_add is not None:
            fetch_add(address, 1, _ATOMIC_SEQ_CST)  # lock xadd: atomic and a full barrier
            if wake and self.load_u32(L.HDR_SERVICE_SLEEPING) == 1:
                futex_wake(address, 1)
        else:
            self.store_u32(L.HDR_DOORBELL, (self.load_u32(L.HDR_DOORBELL) + 1) & 0xFFFFFFFF)
            if wake:
                futex_wake(address, 1)

    def close(self):
        if self._mm is None:
            return
        for name in ("u64", "i64", "u32", "_mv"):
            v = getattr(self, name, None)
            if v is not None:
                v.release()
        self._ctypes_view = None
        try:
            self._mm.close()
        except BufferError:  # a caller still holds a view; the mapping goes with the last reference
            pass
        self._mm = None


class SeqlockChannel:
    """One double-buffered seqlock (docs/protocol.md) at byte `offset` of a mapped segment.

    write(): the single writer's protocol; read(): the reader's, with SEQLOCK_READ_TRIES tries.
    `retries` counts how often a read had to start again (for tests and diagnostics).
    """

    def __init__(self, segment, offset, payload_bytes):
        if offset % 8 or payload_bytes % 8:
            raise ValueError("seqlock channels are 8-byte aligned")
        self._seg = segment
        self._published = offset + L.CH_PUBLISHED
        self._seq = [offset + L.channel_slot_seq_offset(s, payload_bytes) for s in (0, 1)]
        self._payload = [q + 8 for q in self._seq]
        self.payload_bytes = payload_bytes
        self.retries = 0

    def published(self):
        """How many records the writer has published (0 = none yet)."""
        return self._seg.load_u64(self._published)

    def write(self, payload):
        """Publishes `payload` (payload_bytes bytes) as record k = published + 1; returns k.

        Order, as the doc specifies: seq = 2k - 1 (odd), the payload as 8-byte stores, seq = 2k,
        published = k. Only the single writer of the channel may call this.
        """
        if len(payload) != self.payload_bytes:
            raise ValueError(f"payload is {len(payload)} bytes, the channel's is {self.payload_bytes}")
        words = memoryview(bytes(payload)).cast("Q")
        seg = self._seg
        k = seg.load_u64(self._published) + 1
        slot = k & 1
        seg.store_u64(self._seq[slot], 2 * k - 1)
        base = self._payload[slot] >> 3
        u64 = seg.u64
        for i in range(len(words)):
            u64[base + i] = words[i]
        seg.store_u64(self._seq[slot], 2 * k)
        seg.store_u64(self._published, k)
        return k

    def read(self, tries=SEQLOCK_READ_TRIES, _before_copy=None, _after_copy=None):
        """Returns (k, payload bytes) of the newest consistent record, None when none is published
        yet, or "busy" when `tries` attempts all saw the writer lap the reader.

        The reader's protocol: published = k; seq of slot k mod 2 must be 2k; copy the payload;
        re-load seq: unchanged means the copy is consistent, else start again from published.
        `_before_copy` / `_after_copy` are test hooks called around the copy.
        """
        seg = self._seg
        for attempt in range(tries):
            if attempt:
                self.retries += 1
            k = seg.load_u64(self._published)
            if k == 0:
                return None
            slot = k & 1
            if seg.load_u64(self._seq[slot]) != 2 * k:
                continue
            if _before_copy is not None:
                _before_copy()
            data = seg.copy(self._payload[slot], self.payload_bytes)
            if _after_copy is not None:
                _after_copy()
            if seg.load_u64(self._seq[slot]) == 2 * k:
                return k, data
        return "busy"


# ---------------------------------------------------------------------------------------------
# Results.


@dataclass
class Result:
    """The newest force result of a set, as read from its result channel.

    Frames and units: force_W per point in world axes, 1/m; distance_m in metres; force_R and
    torque_R the wrench about frame R = L * T_L_R in R's axes (1/m and 1/m * m); times in
    CLOCK_MONOTONIC nanoseconds (pose_stamp_ns is the stamp the client wrote with the pose).

    `valid` is True only for a record of this registration that is neither stale, nor from a gone
    service or set, nor busy, nor flagged pose_invalid / map_changed, nor (wait_result) older than
    the pose waited for. Whenever it is False the
    forces (force_W, force_R, torque_R) are zero, as the C++ client returns them, and the flags
    say why; the other fields keep what the record held.
    """

    has_result: bool            # a record of this registration was read (False: none yet, or busy)
    pose_seq: int = 0           # the pose the result was computed from (write_pose's return value)
    pose_stamp_ns: int = 0      # that pose's stamp_ns
    computed_ns: int = 0        # when the service wrote the result
    map_frames: int = 0         # depth frames complete in the map the query read
    map_stamp_ns: Optional[int] = None  # sensor stamp of the newest of them (None: no frame yet)
    generation: int = 0         # the slot's generation the result was computed for
    n_cp: int = 0               # control points in the wrench (status has kOk)
    force_R: np.ndarray = field(default_factory=lambda: np.zeros(3))
    torque_R: np.ndarray = field(default_factory=lambda: np.zeros(3))
    wrench_scale: float = 1.0   # clamping factor of eq. 18 (1 = none)
    force_W: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))     # (N, 3)
    distance_m: np.ndarray = field(default_factory=lambda: np.zeros(0))       # (N,)
    status: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))  # (N,) force_status bits
    observed_count: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))  # (N,)
    flags: int = 0
    pose_invalid: bool = False  # flags bit 0: the pose was not finite / not a unit quaternion
    map_changed: bool = False   # flags bit 1: the volume changed during the query
    read_ns: int = 0            # when this client read the record (CLOCK_MONOTONIC)
    stale: bool = False         # read_ns - pose_stamp_ns > the segment's stale_after_ns
    service_gone: bool = False  # service_state != serving, or heartbeat older than 1 s
    set_gone: bool = False      # the slot is free or was assigned again (generation changed)
    busy: bool = False          # the writer lapped the reader SEQLOCK_READ_TRIES times
    timed_out: bool = False     # wait_result: no result for the asked pose within the timeout

    @property
    def valid(self):
        """True when the forces are usable (see the class docstring)."""
        return (self.has_result and not (self.stale or self.service_gone or self.set_gone or self.busy
                                         or self.pose_invalid or self.map_changed or self.timed_out))

    @property
    def latency_ns(self):
        """computed_ns - pose_stamp_ns: from the pose's stamp to the service's result."""
        return self.computed_ns - self.pose_stamp_ns

    def _zero_forces(self):
        self.force_W = np.zeros_like(self.force_W)
        self.force_R = np.zeros(3)
        self.torque_R = np.zeros(3)


def decode_result(payload, point_count):
    """Decodes a result payload (RESULT_PAYLOAD_BYTES bytes) into a Result of `point_count` points
    (the registration's), without the liveness flags (RealtimeSet.read_latest adds those)."""
    rec = np.frombuffer(payload, dtype=L.RESULT_PAYLOAD_DTYPE, count=1)[0]
    n = min(int(point_count), int(rec["point_count"]), L.SEGMENT_MAX_POINTS)
    pts = rec["points"][:n]
    flags = int(rec["flags"])
    map_stamp = int(rec["map_stamp_ns"])
    return Result(
        has_result=True,
        pose_seq=int(rec["pose_seq"]),
        pose_stamp_ns=int(rec["pose_stamp_ns"]),
        computed_ns=int(rec["computed_ns"]),
        map_frames=int(rec["map_frames"]),
        map_stamp_ns=None if map_stamp == INT64_MIN else map_stamp,
        generation=int(rec["generation"]),
        n_cp=int(rec["n_cp"]),
        force_R=np.array(rec["force_R"], dtype=np.float64),
        torque_R=np.array(rec["torque_R"], dtype=np.float64),
        wrench_scale=float(rec["wrench_scale"]),
        force_W=np.array(pts["force_W"], dtype=np.float64).reshape(n, 3),
        distance_m=np.array(pts["distance_m"], dtype=np.float64),
        status=np.array(pts["status"], dtype=np.uint32),
        observed_count=np.array(pts["observed_count"], dtype=np.uint32),
        flags=flags,
        pose_invalid=bool(flags & L.RESULT_FLAG_POSE_INVALID),
        map_changed=bool(flags & L.RESULT_FLAG_MAP_CHANGED),
    )


def encode_pose_payload(pose_seq, stamp_ns, t_W_L, q_W_L):
    """The 72-byte pose payload: pose_seq u64, stamp_ns i64, t_W_L 3 x f64, q_W_L 4 x f64 (x, y, z, w)."""
    return struct.pack("<Qq3d4d", pose_seq, stamp_ns, *t_W_L, *q_W_L)


# ---------------------------------------------------------------------------------------------


class RealtimeSet:
    """A registered control-point set: write poses T_W_L, read forces, through shared memory.

    Usually made by Client.register_set(); RealtimeSet(segment, set_index, generation) opens a set
    registered elsewhere (its registering process must not write poses at the same time: each
    pose channel has exactly one writer). Use as a context manager or call close().

    Raises RuntimeError off x86-64 (see the module docstring), OSError if the segment cannot be
    opened, SegmentLayoutError (a ValueError) naming the header field that differs from the
    version-1 layout, ValueError for a bad set index and SetGoneError if the slot is not active
    with `generation`.
    """

    def __init__(self, segment, set_index, generation, client=None):
        self._seg = None
        seg = _Segment(segment)
        try:
            if isinstance(set_index, bool) or not isinstance(set_index, (int, np.integer)) \
                    or not 0 <= set_index < seg.max_sets:
                raise ValueError(f"set index must be an integer in 0 ... {seg.max_sets - 1}, got {set_index!r}")
            self.set_index = int(set_index)
            self.generation = int(generation)
            self.segment_name = segment
            self._slot = L.SEGMENT_SETS_OFFSET + self.set_index * L.SEGMENT_SET_BYTES
            self._seg = seg
            state, gen = self._slot_state()
            if state != L.SLOT_ACTIVE or gen != self.generation:
                raise SetGoneError(f"set {self.set_index} of {segment} is not active with generation "
                                   f"{self.generation} (state {state}, generation {gen})")
            slot = seg.copy(self._slot, L.SLOT_POSE_CHANNEL)
            count = struct.unpack_from("<I", slot, L.SLOT_POINT_COUNT)[0]
            if not 1 <= count <= L.SEGMENT_MAX_POINTS:
                raise SegmentLayoutError(f"set {self.set_index} of {segment}: point_count {count} not in 1 ... 64")
            self.point_count = count
            self.owner_pid = struct.unpack_from("<I", slot, L.SLOT_OWNER_PID)[0]
            self.name = slot[L.SLOT_NAME: L.SLOT_NAME + 32].rstrip(b"\0").decode("utf-8", "replace")
            self.t_L_R = np.array(struct.unpack_from("<3d", slot, L.SLOT_T_L_R))
            self.q_L_R = np.array(struct.unpack_from("<4d", slot, L.SLOT_Q_L_R))
            self.points_L = np.array(struct.unpack_from(f"<{3 * count}d", slot, L.SLOT_P_L)).reshape(count, 3)
            self._poses = SeqlockChannel(seg, self._slot + L.SLOT_POSE_CHANNEL, L.POSE_PAYLOAD_BYTES)
            self._results = SeqlockChannel(seg, self._slot + L.SLOT_RESULT_CHANNEL, L.RESULT_PAYLOAD_BYTES)
            self._client = client
        except BaseException:
            self._seg = None
            seg.close()
            raise

    # -- introspection -------------------------------------------------------------------------

    @property
    def T_L_R(self):
        """The wrench frame R in the link frame L, a 4x4 transform (metres)."""
        return matrix_from_tq(self.t_L_R, self.q_L_R)

    @property
    def closed(self):
        """True once close() (or unregister()) has unmapped the segment."""
        return self._seg is None

    def _check_open(self):
        if self._seg is None:
            raise ValueError("the RealtimeSet is closed")

    def _slot_state(self):
        return self._seg.load_u32(self._slot + L.SLOT_STATE), self._seg.load_u32(self._slot + L.SLOT_GENERATION)

    def service_gone(self, now_ns=None):
        """True if the service is not serving: service_state != 1 or heartbeat_ns older than 1 s."""
        self._check_open()
        now = _monotonic_ns() if now_ns is None else now_ns
        return (self._seg.load_u32(L.HDR_SERVICE_STATE) != L.SERVICE_SERVING
                or now - self._seg.load_i64(L.HDR_HEARTBEAT_NS) > L.SERVICE_GONE_AFTER_NS)

    def set_gone(self):
        """True if the slot is free or holds another registration (its generation changed)."""
        self._check_open()
        state, gen = self._slot_state()
        return state != L.SLOT_ACTIVE or gen != self.generation

    def stale_after_ns(self):
        """The segment's staleness bound, ns: a result whose pose is older than this is stale."""
        self._check_open()
        return self._seg.load_i64(L.HDR_STALE_AFTER_NS)

    # -- poses ---------------------------------------------------------------------------------

    def write_pose(self, T_W_L, stamp_ns=None, wake=True):
        """Publishes the link pose T_W_L (link frame L -> world W) and rings the service's doorbell.

        T_W_L     a 4x4 rigid transform, or a pair (t_W_L in metres, q_W_L as x, y, z, w with unit
                  norm within 1e-3); finite.
        stamp_ns  when the pose was measured, CLOCK_MONOTONIC ns (default: now). Staleness of the
                  result is judged against it.
        wake      False: no system call (the service finds the pose within its longest sleep,
                  `--rt-max-sleep-us`, like the C++ Wake::kNever).

        Returns pose_seq (>= 1, increasing), the number wait_result() waits for. The pose payload
        is written with aligned 8-byte stores, in the doc's order: seq = 2k - 1, payload, seq = 2k,
        published = k. Python has no atomic stores; aligned 8-byte writes through a
        memoryview.cast("Q") of the mapping are single `mov` instructions in practice, and x86-64
        keeps stores in program order (the module docstring says more). The doorbell is then
        rung with libatomic's lock xadd where it is found, else with a plain increment and an
        unconditional FUTEX_WAKE (doorbell_mode()).
        """
        self._check_open()
        t, q = pose_to_tq(T_W_L, "T_W_L", float("inf"))
        if stamp_ns is None:
            stamp_ns = _monotonic_ns()
        stamp = int(stamp_ns)
        if not INT64_MIN <= stamp < (1 << 63):
            raise ValueError(f"stamp_ns must fit a signed 64-bit integer, got {stamp}")
        pose_seq = self._poses.published() + 1  # == the record number write() is about to use
        k = self._poses.write(encode_pose_payload(pose_seq, stamp, t, q))
        assert k == pose_seq
        self._seg.ring_doorbell(wake=wake)
        return pose_seq

    # -- results -------------------------------------------------------------------------------

    def read_latest(self):
        """The newest result of this set, never blocking.

        Always returns a Result: has_result is False when the service has written none for this
        registration yet (or `busy` is set: the writer lapped the reader 8 times). stale,
        service_gone and set_gone are computed as docs/protocol.md says, at read_ns; whenever the
        result is not `valid` its forces are zero.
        """
        self._check_open()
        got = self._results.read()
        now = _monotonic_ns()
        if got is None or got == "busy":
            r = Result(has_result=False, busy=(got == "busy"))
        else:
            r = decode_result(got[1], self.point_count)
            if r.generation != self.generation:  # a result of the slot's previous registration
                r = Result(has_result=False)
        if not r.has_result:
            r.force_W = np.zeros((self.point_count, 3))
            r.distance_m = np.zeros(self.point_count)
            r.status = np.zeros(self.point_count, np.uint32)
            r.observed_count = np.zeros(self.point_count, np.uint32)
        r.read_ns = now
        r.service_gone = self.service_gone(now)
        r.set_gone = self.set_gone()
        if r.has_result:
            r.stale = now - r.pose_stamp_ns > self._seg.load_i64(L.HDR_STALE_AFTER_NS)
        if not r.valid:
            r._zero_forces()
        return r

    def wait_result(self, pose_seq, timeout_s, poll_s=20e-6):
        """Waits for the result of pose `pose_seq` (or a later one) and returns it.

        Polls read_latest() every poll_s seconds (the service signals nothing to clients) for at
        most timeout_s seconds. Returns early, with the flag set and zero forces, when the
        service or the set is gone. On timeout returns the newest Result with timed_out = True
        (and zero forces). Check `result.valid` before using the forces.
        """
        deadline = time.monotonic() + timeout_s
        while True:
            r = self.read_latest()
            if (r.has_result and r.pose_seq >= pose_seq) or r.service_gone or r.set_gone:
                return r
            if time.monotonic() >= deadline:
                r.timed_out = True
                r._zero_forces()
                return r
            time.sleep(poll_s)

    # -- lifetime ------------------------------------------------------------------------------

    def unregister(self):
        """Frees the slot at the service (through the Client that registered it) and closes."""
        if self._client is None:
            raise ValueError("this RealtimeSet was not made by Client.register_set; unregister through a Client")
        self._client.unregister_set(self)

    def close(self):
        """Unmaps the segment (the registration stays; see unregister())."""
        if self._seg is not None:
            self._seg.close()
            self._seg = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    def __repr__(self):
        return (f"RealtimeSet(segment={getattr(self, 'segment_name', '?')!r}, set_index={getattr(self, 'set_index', '?')}, "
                f"generation={getattr(self, 'generation', '?')}, closed={self.closed})")
