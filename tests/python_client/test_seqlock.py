"""The seqlock reader of RealtimeSet against a writer that follows docs/protocol.md: in this process
(deterministic interleavings through the reader's test hooks) and in another process (as fast as
it can, and killed mid-record)."""

import multiprocessing
import signal
import time

import numpy as np
import pytest

from conftest import needs_realtime
from fake_service import consistent_record_fields, killed_writer, pose_writer, stress_writer
from forcefield_client import RealtimeSet
from forcefield_client.realtime import decode_result

pytestmark = needs_realtime

POINTS = [(0.0, 0.0, 0.1), (0.0, 0.05, 0.1), (0.02, 0.0, 0.0)]


def check_consistent(r, n_points=len(POINTS)):
    """A record of the stress writer is consistent when every field belongs to the same k."""
    k = r.pose_seq
    assert r.has_result and k >= 1
    assert r.map_frames == k and r.n_cp == k % 1000
    assert np.array_equal(r.force_R, [k, k + 0.5, -k]) and np.array_equal(r.torque_R, [2 * k, 0, 1])
    assert np.array_equal(r.force_W, [[k + i, -k, i] for i in range(n_points)])
    assert np.array_equal(r.distance_m, [float(k)] * n_points)
    assert np.array_equal(r.status, np.arange(n_points)) and np.all(r.observed_count == (k & 0xFFFF))


def open_set(segment, s=2):
    segment.register(s, POINTS, generation=1)
    return RealtimeSet(segment.name, s, 1)


def test_nothing_published_yet(segment):
    with open_set(segment) as rt:
        r = rt.read_latest()
        assert not r.has_result and not r.valid and not r.busy
        assert r.force_W.shape == (3, 3) and not r.force_W.any()


def test_each_record_is_read_back(segment):
    with open_set(segment) as rt:
        for k in range(1, 6):
            segment.heartbeat()
            segment.write_result(2, **consistent_record_fields(k, 3))
            r = rt.read_latest()
            check_consistent(r)
            assert r.pose_seq == k and r.valid  # fresh, serving, set active
            assert rt._results.retries == 0


def test_a_writer_lapping_the_reader_makes_it_start_again(segment):
    with open_set(segment) as rt:
        segment.write_result(2, **consistent_record_fields(1, 3))
        laps = []

        def writer_laps():  # during the copy the writer publishes two records: slot k mod 2 is rewritten
            if len(laps) < 2:
                laps.append(1)
                for _ in range(2):
                    segment.write_result(2, **consistent_record_fields(segment.q[(segment.slot(2) + 1856) // 8] + 1, 3))

        got = rt._results.read(_after_copy=writer_laps)
        assert got != "busy" and got[0] == 5  # 1, then 3 after the first lap, then 5
        assert rt._results.retries == 2


def test_a_writer_mid_record_in_the_copied_slot_is_detected(segment):
    with open_set(segment) as rt:
        segment.write_result(2, **consistent_record_fields(1, 3))
        segment.write_result(2, **consistent_record_fields(2, 3))
        done = []

        def tear():  # between the seq check and the copy: record 3 complete, record 4 half written in slot 0
            if not done:
                done.append(1)
                segment.write_result(2, **consistent_record_fields(3, 3))
                segment.write_result(2, **consistent_record_fields(4, 3), stop_after="half_payload")

        k, payload = rt._results.read(_before_copy=tear)
        assert k == 3 and rt._results.retries == 1


def test_busy_after_eight_laps(segment):
    with open_set(segment) as rt:
        segment.write_result(2, **consistent_record_fields(1, 3))

        def always_lap():
            for _ in range(2):
                segment.write_result(2, **consistent_record_fields(1, 3))

        assert rt._results.read(_after_copy=always_lap) == "busy"
        rt._results.read = lambda: "busy"  # what read_latest reports then
        r = rt.read_latest()
        assert r.busy and not r.has_result and not r.valid and not r.force_R.any()


@pytest.mark.parametrize("stop_after", ["odd_seq", "half_payload"])
def test_a_writer_killed_mid_record_leaves_the_previous_record_readable(segment, stop_after):
    segment.register(2, POINTS, generation=1)
    ctx = multiprocessing.get_context("fork")
    p = ctx.Process(target=killed_writer, args=(segment.name, 2, 3, 7, stop_after))
    p.start()
    p.join(20)
    assert p.exitcode == -signal.SIGKILL
    base = segment.slot(2) + 1856
    assert segment.q[base // 8] == 7                              # published: 7 records
    assert segment.q[(base + 16) // 8] == 2 * 8 - 1               # slot 0 (record 8): seq left odd
    with RealtimeSet(segment.name, 2, 1) as rt:
        segment.heartbeat()
        r = rt.read_latest()
        check_consistent(r)
        assert r.pose_seq == 7 and rt._results.retries == 0


def test_records_read_while_another_process_writes_are_consistent_and_monotone(segment):
    segment.register(2, POINTS, generation=1)
    rng = np.random.default_rng(7)

    def slow_copy():  # widen the window between the seq check and the copy, so the writer laps
        x = rng.random()
        if x < 0.01:
            # Now and then hand the core over: with the writer on the same core (a loaded machine,
            # ctest -j2 on two cores) a busy wait far shorter than a time slice never lets it run
            # inside the window, and the lap this test wants to see did not happen (CI, 2026-12-25).
            time.sleep(2e-3)
        elif x < 0.3:
            t_end = time.perf_counter() + rng.random() * 40e-6
            while time.perf_counter() < t_end:
                pass

    n_records = 20000
    ctx = multiprocessing.get_context("fork")
    started = ctx.Event()
    p = ctx.Process(target=stress_writer, args=(segment.name, 2, n_records, 3, started))
    with RealtimeSet(segment.name, 2, 1) as rt:
        p.start()
        assert started.wait(20)
        last, reads, busy = 0, 0, 0
        deadline = time.monotonic() + 120
        while p.is_alive() or last < n_records:
            assert time.monotonic() < deadline, f"no end: last record read {last}, writer alive {p.is_alive()}"
            got = rt._results.read(_before_copy=slow_copy)
            if got is None:
                continue
            if got == "busy":
                busy += 1
                continue
            r = decode_result(got[1], 3)
            check_consistent(r)
            assert r.pose_seq >= last, "a record older than one read before"
            assert got[0] == r.pose_seq  # record k carries pose_seq k
            last = r.pose_seq
            reads += 1
            if not p.is_alive() and last == n_records:
                break
        p.join(20)
    assert p.exitcode == 0
    assert last == n_records and reads > 100
    # The interleavings the re-check exists for did happen (else this test proves little).
    assert rt._results.retries > 0, "the writer never lapped the reader"


def test_poses_written_by_another_process_reach_the_service_consistent_and_monotone(segment):
    segment.register(1, POINTS, generation=5)
    rng = np.random.default_rng(3)

    def slow_copy():
        if rng.random() < 0.3:
            t_end = time.perf_counter() + rng.random() * 40e-6
            while time.perf_counter() < t_end:
                pass

    n_poses = 20000
    ctx = multiprocessing.get_context("fork")
    started = ctx.Event()
    p = ctx.Process(target=pose_writer, args=(segment.name, 1, 5, n_poses, started))
    p.start()
    assert started.wait(20)
    last, reads = 0, 0
    deadline = time.monotonic() + 120
    while last < n_poses:
        assert time.monotonic() < deadline and (p.is_alive() or p.exitcode == 0), "writer failed"
        got = segment.read_pose(1, with_record=True, before_copy=slow_copy)
        if got is None:
            continue
        k, pose_seq, stamp, t, q = got
        assert pose_seq == k and stamp == 10 * k and t == (k, 2.0 * k, -float(k)) and q == (0, 0, 0, 1)
        assert k >= last
        last, reads = k, reads + 1
    p.join(20)
    assert p.exitcode == 0 and reads > 100
