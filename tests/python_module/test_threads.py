"""The GIL is released while the engine works, and the documented threading rule holds: any
thread may call any method; forces run beside integration (docs/python.md, threading)."""

import threading
import time

import numpy as np

from conftest import POINTS_W, make_volume

# A second thread that only counts must get at least this many turns in all the integrate() calls
# together (and as many in all the forces() calls); with the GIL held for each call it gets none (a
# C++ call holding the GIL never lets another Python thread run — checked by building the module
# without the release: 0 turns). The calls take tens of milliseconds in all on lavapipe and the
# counter loop turns thousands of times per millisecond when it has a core, so the bound leaves a
# wide margin even when other tests load both cores (ctest -j2), which can starve single calls.
MIN_TURNS_DURING_THE_CALLS = 100


# 1000 control points with n = 15: a forces() call of about 6 ms on lavapipe, so the windows in
# which the counter must run are as long as the integrate calls' (a 7-point call of a fraction of a
# millisecond left the counter no turn at all when other tests loaded both cores).
HEAVY_POINTS_W = np.random.default_rng(1).uniform((-0.2, -0.2, 0.0), (0.2, 0.2, 0.3), (1000, 3))


class Counter(threading.Thread):
    def __init__(self):
        super().__init__(daemon=True)
        self.stop = False
        self.stamps = []

    def run(self):
        while not self.stop:
            self.stamps.append(time.perf_counter())

    def turns_between(self, t0, t1):
        stamps = np.array(self.stamps)
        return int(((stamps > t0) & (stamps < t1)).sum())


def test_a_second_python_thread_runs_while_integrate_and_forces_run(engine, dataset):
    volume = make_volume(engine)
    counter = Counter()
    counter.start()
    time.sleep(0.01)
    integrate_turns, forces_turns = [], []
    for depth, T_W_C in zip(dataset["depth"], dataset["T_W_C"]):
        t0 = time.perf_counter()
        volume.integrate(depth, dataset["K"], T_W_C)
        t1 = time.perf_counter()
        integrate_turns.append(counter.turns_between(t0, t1))
        t0 = time.perf_counter()
        for _ in range(20):
            volume.forces(HEAVY_POINTS_W, n=15, step=1)
        t1 = time.perf_counter()
        forces_turns.append(counter.turns_between(t0, t1))
    counter.stop = True
    counter.join()
    assert sum(integrate_turns) >= MIN_TURNS_DURING_THE_CALLS, integrate_turns
    assert sum(forces_turns) >= MIN_TURNS_DURING_THE_CALLS, forces_turns
    # Most windows, not one lucky one: the counter ran during at least half of them.
    assert sum(t > 0 for t in integrate_turns) >= len(integrate_turns) / 2, integrate_turns
    assert sum(t > 0 for t in forces_turns) >= len(forces_turns) / 2, forces_turns


def test_forces_from_other_threads_while_integrating_and_resetting(engine, dataset):
    """Queries on three threads while the main thread integrates, reads and resets: no error, every
    result is one of a complete map (the frame count it reports is whole), and the final volume is
    the same as a volume fused with nobody querying."""
    volume = make_volume(engine)
    reference = make_volume(engine)
    errors, frames_seen = [], []
    stop = threading.Event()

    def query():
        try:
            while not stop.is_set():
                result = volume.wrench(POINTS_W, backend="auto")
                frames_seen.append(result.map_state["frames"])
                assert np.all(np.isfinite(result.force_R))
        except Exception as e:  # noqa: BLE001 - reported by the main thread
            errors.append(e)

    threads = [threading.Thread(target=query) for _ in range(3)]
    for t in threads:
        t.start()
    try:
        for repeat in range(2):
            for depth, T_W_C in zip(dataset["depth"], dataset["T_W_C"]):
                volume.integrate(depth, dataset["K"], T_W_C)
                volume.read((0, 0, 0), (8, 8, 8))
            if repeat == 0:
                volume.reset()
    finally:
        stop.set()
        for t in threads:
            t.join()
    assert not errors, errors
    assert frames_seen and max(frames_seen) <= len(dataset["depth"])
    for depth, T_W_C in zip(dataset["depth"], dataset["T_W_C"]):
        reference.integrate(depth, dataset["K"], T_W_C)
    assert np.array_equal(volume.tsdf(), reference.tsdf())
    assert np.array_equal(volume.weight(), reference.weight())
    assert np.array_equal(volume.forces(POINTS_W), reference.forces(POINTS_W))


def test_two_volumes_integrate_on_two_threads(engine, dataset):
    volumes = [make_volume(engine, merge="average"), make_volume(engine, merge="minimum")]
    errors = []

    def fuse(v):
        try:
            for depth, T_W_C in zip(dataset["depth"], dataset["T_W_C"]):
                v.integrate(depth, dataset["K"], T_W_C)
        except Exception as e:  # noqa: BLE001
            errors.append(e)

    threads = [threading.Thread(target=fuse, args=(v,)) for v in volumes]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert all(v.frames_integrated == len(dataset["depth"]) for v in volumes)
