"""Fixtures of the Python client's tests. Runs without a service: the service's side of each
plane is played by the test (fake_service.py, ZeroMQ sockets in a temporary folder)."""

import os
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
# `pytest tests/python_client` works without PYTHONPATH=python (CTest sets it anyway).
if os.path.join(REPO, "python") not in sys.path:
    sys.path.insert(0, os.path.join(REPO, "python"))
sys.path.insert(0, HERE)

import forcefield_client  # noqa: E402
from fake_service import FakeSegment  # noqa: E402

needs_realtime = pytest.mark.skipif(not forcefield_client.realtime_supported(),
                                    reason="the real-time plane's Python client runs on x86-64 Linux only")


@pytest.fixture
def segment():
    """A fresh fake real-time segment in /dev/shm, removed afterwards."""
    seg = FakeSegment()
    try:
        yield seg
    finally:
        seg.close()


@pytest.fixture
def repo_root():
    return REPO
