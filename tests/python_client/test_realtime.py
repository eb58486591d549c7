"""RealtimeSet: the segment checks, the pose writer, the doorbell and futex wake-up, and the
stale / service_gone / set_gone logic of docs/protocol.md."""

import ctypes
import multiprocessing
import os
import struct
import threading
import time

import numpy as np
import pytest

from conftest import needs_realtime
from fake_service import FakeSegment, now_ns
from forcefield_client import RealtimeSet, SegmentLayoutError, SetGoneError, matrix_from_tq
from forcefield_client import realtime as rtmod

pytestmark = needs_realtime

POINTS = [(0.0, 0.0, 0.1), (0.0, 0.05, 0.1)]


def result_of(segment, k=1, pose_stamp_ns=None, flags=0, generation=1, s=0):
    return segment.write_result(
        s, pose_seq=k, pose_stamp_ns=now_ns() if pose_stamp_ns is None else pose_stamp_ns, generation=generation,
        point_count=2, flags=flags, n_cp=2, force_R=(1.0, 2.0, 3.0), torque_R=(0.1, 0.2, 0.3), wrench_scale=0.5,
        map_frames=4, map_stamp_ns=123, points=[((1, 0, 0), 0.05, 1, 27), ((0, 1, 0), 0.07, 1 | 8, 26)])


# -- opening -------------------------------------------------------------------------------------


def test_open_reads_the_registration(segment):
    segment.register(3, POINTS, generation=9, name="link7", t_L_R=(0.0, 0.0, 0.2), q_L_R=(0, 0, 1, 0), pid=4242)
    with RealtimeSet(segment.name, 3, 9) as rt:
        assert (rt.set_index, rt.generation, rt.point_count, rt.name, rt.owner_pid) == (3, 9, 2, "link7", 4242)
        assert np.array_equal(rt.points_L, POINTS)
        assert np.allclose(rt.T_L_R, [[-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 1, 0.2], [0, 0, 0, 1]])
        assert rt.stale_after_ns() == segment.TEST_STALE_AFTER_NS
    assert rt.closed
    with pytest.raises(ValueError, match="closed"):
        rt.read_latest()


@pytest.mark.parametrize("offset, fmt, value, field", [
    (0, "4s", b"FFRX", "magic"), (4, "<H", 2, "version"), (6, "<H", 255, "header_bytes"),
    (24, "<Q", 4096, "set_bytes"), (32, "<Q", 512, "sets_offset"), (12, "<I", 32, "max_points"),
    (16, "<Q", 131329, "segment_bytes"),
])
def test_a_segment_of_another_layout_is_refused_naming_the_field(segment, offset, fmt, value, field):
    segment.register(0, POINTS)
    segment.poke(offset, fmt, value)
    with pytest.raises(SegmentLayoutError, match=rf"{segment.name}: {field} is .* this client speaks"):
        RealtimeSet(segment.name, 0, 1)
    assert issubclass(SegmentLayoutError, ValueError)


def test_a_short_segment_is_refused():
    name = f"/ffpytest-{os.getpid()}-short"
    fd = os.open("/dev/shm/" + name[1:], os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        os.ftruncate(fd, 100)
        with pytest.raises(SegmentLayoutError, match="shorter than its 256-byte header"):
            RealtimeSet(name, 0, 1)
    finally:
        os.close(fd)
        os.unlink("/dev/shm/" + name[1:])


def test_missing_segment_and_bad_names():
    with pytest.raises(FileNotFoundError):
        RealtimeSet(f"/ffpytest-{os.getpid()}-absent", 0, 1)
    for bad in ("no-slash", "/a/b", "/", 7):
        with pytest.raises(ValueError, match="segment name"):
            RealtimeSet(bad, 0, 1)


def test_slot_checks(segment):
    segment.register(1, POINTS, generation=4)
    with pytest.raises(ValueError, match=r"set index must be an integer in 0 ... 15"):
        RealtimeSet(segment.name, 16, 4)
    with pytest.raises(SetGoneError, match="not active with generation 5 .*generation 4"):
        RealtimeSet(segment.name, 1, 5)
    with pytest.raises(SetGoneError, match=r"state 0"):
        RealtimeSet(segment.name, 2, 1)


# -- poses and the doorbell ----------------------------------------------------------------------


def test_write_pose_publishes_in_the_pose_channel(segment):
    segment.register(0, POINTS)
    with RealtimeSet(segment.name, 0, 1) as rt:
        q = (0.0, np.sin(0.3), 0.0, np.cos(0.3))
        T = matrix_from_tq((0.4, -0.1, 0.25), q)
        bell = segment.doorbell()
        for k in range(1, 6):
            assert rt.write_pose(T, stamp_ns=1000 + k) == k
            pose_seq, stamp, t, qq = segment.read_pose(0)
            assert (pose_seq, stamp) == (k, 1000 + k)
            assert np.allclose(t, (0.4, -0.1, 0.25)) and np.allclose(qq, q)
            assert segment.doorbell() == bell + k
        assert segment.pose_published(0) == 5
        # (t, q) form, default stamp = now by CLOCK_MONOTONIC, and the doc's odd/even seqs
        before = now_ns()
        assert rt.write_pose(((1.0, 2.0, 3.0), (0, 0, 0, 1)), wake=False) == 6
        pose_seq, stamp, t, qq = segment.read_pose(0)
        assert pose_seq == 6 and before <= stamp <= now_ns() and t == (1.0, 2.0, 3.0)
        ch = segment.slot(0) + 1664
        assert segment.q[(ch + 16) // 8] == 12 and segment.q[(ch + 16 + 80) // 8] == 10  # slot 0: record 6, slot 1: record 5
        with pytest.raises(ValueError, match="T_W_L quaternion"):
            rt.write_pose(((0, 0, 0), (0, 0, 0, 2)))
        with pytest.raises(ValueError, match="T_W_L must be finite"):
            rt.write_pose(np.full((4, 4), np.inf))
        assert segment.pose_published(0) == 6  # refused poses publish nothing


def test_a_reopened_set_continues_the_pose_sequence(segment):
    segment.register(0, POINTS)
    with RealtimeSet(segment.name, 0, 1) as rt:
        rt.write_pose(np.eye(4))
        rt.write_pose(np.eye(4))
    with RealtimeSet(segment.name, 0, 1) as rt:
        assert rt.write_pose(np.eye(4)) == 3


def test_the_doorbell_is_atomic_with_libatomic():
    assert rtmod.doorbell_mode() == "atomic", "libatomic.so.1 (Debian libatomic1) not found: plain doorbell"


def test_the_plain_doorbell_fallback(segment, monkeypatch):
    segment.register(0, POINTS)
    monkeypatch.setattr(rtmod, "_get_libatomic", lambda: None)
    assert rtmod.doorbell_mode() == "plain"
    woken = []
    monkeypatch.setattr(rtmod, "futex_wake", lambda address, count=1: woken.append(address) or 0)
    with RealtimeSet(segment.name, 0, 1) as rt:
        rt.write_pose(np.eye(4))
        assert segment.doorbell() == 1
        assert woken == [rt._seg.base_address + 56]  # woken whatever service_sleeping says
        rt.write_pose(np.eye(4), wake=False)
        assert segment.doorbell() == 2 and len(woken) == 1


def test_wake_only_when_the_service_sleeps(segment, monkeypatch):
    segment.register(0, POINTS)
    woken = []
    monkeypatch.setattr(rtmod, "futex_wake", lambda address, count=1: woken.append(address) or 0)
    with RealtimeSet(segment.name, 0, 1) as rt:
        rt.write_pose(np.eye(4))
        assert woken == []
        segment.set_sleeping(1)
        rt.write_pose(np.eye(4))
        assert woken == [rt._seg.base_address + 56]
        rt.write_pose(np.eye(4), wake=False)
        assert len(woken) == 1


def _sleeping_service(name, result, ready):
    """Child process: the service's side of the wake-up, FUTEX_WAIT on the doorbell."""
    seg = FakeSegment.attach(name)
    base = ctypes.addressof(ctypes.c_char.from_buffer(seg.mm))
    seg.set_sleeping(1)
    seen = seg.doorbell()
    ready.set()
    t0 = time.monotonic()
    outcome = rtmod.futex_wait(base + 56, seen, 10.0)
    result.put((outcome, time.monotonic() - t0, seg.doorbell(), seg.pose_published(0)))


@pytest.mark.parametrize("plain", [False, True])
def test_a_pose_wakes_a_service_waiting_on_the_doorbell(segment, monkeypatch, plain):
    if plain:
        monkeypatch.setattr(rtmod, "_get_libatomic", lambda: None)
    segment.register(0, POINTS)
    ctx = multiprocessing.get_context("fork")
    result, ready = ctx.Queue(), ctx.Event()
    p = ctx.Process(target=_sleeping_service, args=(segment.name, result, ready))
    p.start()
    with RealtimeSet(segment.name, 0, 1) as rt:
        assert ready.wait(10)
        time.sleep(0.2)  # let it enter FUTEX_WAIT
        rt.write_pose(np.eye(4))
        outcome, waited_s, bell, published = result.get(timeout=10)
    p.join(10)
    assert outcome in ("woken", "changed") and waited_s < 5.0
    assert bell == 1 and published == 1


# -- results and liveness ------------------------------------------------------------------------


def test_a_fresh_result_is_valid_and_decoded(segment):
    segment.register(0, POINTS)
    with RealtimeSet(segment.name, 0, 1) as rt:
        result_of(segment, k=1)
        r = rt.read_latest()
        assert r.valid and r.has_result and not (r.stale or r.service_gone or r.set_gone or r.busy)
        assert r.pose_seq == 1 and r.map_frames == 4 and r.map_stamp_ns == 123 and r.n_cp == 2
        assert np.array_equal(r.force_R, [1, 2, 3]) and np.array_equal(r.torque_R, [0.1, 0.2, 0.3])
        assert r.wrench_scale == 0.5
        assert np.array_equal(r.force_W, [[1, 0, 0], [0, 1, 0]]) and np.array_equal(r.distance_m, [0.05, 0.07])
        assert r.status.dtype == np.uint32 and list(r.status) == [1, 9] and list(r.observed_count) == [27, 26]
        assert r.force_W.shape == (2, 3) and r.distance_m.shape == (2,)
        assert r.read_ns >= r.computed_ns >= r.pose_stamp_ns


def test_no_frame_in_the_map_is_none(segment):
    segment.register(0, POINTS)
    with RealtimeSet(segment.name, 0, 1) as rt:
        segment.write_result(0, pose_seq=1, pose_stamp_ns=now_ns(), point_count=2)
        assert rt.read_latest().map_stamp_ns is None


def assert_zero_forces(r):
    assert not r.valid
    assert not r.force_W.any() and not r.force_R.any() and not r.torque_R.any()


def test_stale(segment):
    segment.register(0, POINTS)
    segment.set_stale_after_ns(20_000_000)  # the doc's default
    with RealtimeSet(segment.name, 0, 1) as rt:
        result_of(segment, k=1, pose_stamp_ns=now_ns() - 25_000_000)  # 25 ms old, bound 20 ms
        r = rt.read_latest()
        assert r.stale and not r.service_gone and not r.set_gone
        assert_zero_forces(r)
        assert np.array_equal(r.distance_m, [0.05, 0.07])  # the rest as the record holds it
        segment.set_stale_after_ns(10_000_000_000)
        r = rt.read_latest()
        assert not r.stale and r.valid and r.force_R.any()


def test_service_gone(segment):
    segment.register(0, POINTS)
    with RealtimeSet(segment.name, 0, 1) as rt:
        result_of(segment, k=1)
        assert rt.read_latest().valid
        segment.heartbeat(now_ns() - 1_100_000_000)  # older than 1 s
        r = rt.read_latest()
        assert r.service_gone and rt.service_gone()
        assert_zero_forces(r)
        segment.heartbeat(now_ns() - 900_000_000)
        assert not rt.service_gone()
        for state in (0, 2):
            segment.set_state(state)
            r = rt.read_latest()
            assert r.service_gone
            assert_zero_forces(r)
        segment.set_state(1)
        assert rt.read_latest().valid


def test_set_gone(segment):
    segment.register(0, POINTS, generation=1)
    with RealtimeSet(segment.name, 0, 1) as rt:
        result_of(segment, k=1)
        assert rt.read_latest().valid
        segment.free(0)
        r = rt.read_latest()
        assert r.set_gone and rt.set_gone()
        assert_zero_forces(r)
        segment.register(0, POINTS, generation=2)  # the slot assigned again, to someone else
        r = rt.read_latest()
        assert r.set_gone and not r.has_result
        assert_zero_forces(r)


def test_a_result_of_the_previous_registration_is_not_ours(segment):
    segment.register(0, POINTS, generation=3)
    with RealtimeSet(segment.name, 0, 3) as rt:
        result_of(segment, k=1, generation=2)
        r = rt.read_latest()
        assert not r.has_result and not r.set_gone
        assert_zero_forces(r)


@pytest.mark.parametrize("flags, attr", [(1, "pose_invalid"), (2, "map_changed")])
def test_flags(segment, flags, attr):
    segment.register(0, POINTS)
    with RealtimeSet(segment.name, 0, 1) as rt:
        result_of(segment, k=1, flags=flags)
        r = rt.read_latest()
        assert getattr(r, attr) and r.flags == flags
        assert_zero_forces(r)


def test_wait_result(segment):
    segment.register(0, POINTS)
    with RealtimeSet(segment.name, 0, 1) as rt:
        seq = rt.write_pose(np.eye(4))

        def service():
            time.sleep(0.05)
            pose_seq, stamp, _, _ = segment.read_pose(0)
            segment.heartbeat()
            result_of(segment, k=pose_seq, pose_stamp_ns=stamp)

        th = threading.Thread(target=service)
        th.start()
        t0 = time.monotonic()
        r = rt.wait_result(seq, timeout_s=5)
        th.join()
        assert r.valid and r.pose_seq == seq and not r.timed_out and time.monotonic() - t0 < 4
        # A pose nobody answers: times out with the old result, flagged, forces zero.
        t0 = time.monotonic()
        r = rt.wait_result(seq + 1, timeout_s=0.05)
        assert r.timed_out and r.pose_seq == seq and 0.05 <= time.monotonic() - t0 < 1
        assert_zero_forces(r)
        # A gone service ends the wait at once.
        segment.set_state(2)
        t0 = time.monotonic()
        r = rt.wait_result(seq + 1, timeout_s=5)
        assert r.service_gone and not r.timed_out and time.monotonic() - t0 < 1
