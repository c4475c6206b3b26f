"""Shared fixtures."""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"


@pytest.fixture
def repo() -> Path:
    """The repository root (for shipped configs)."""
    return REPO


@pytest.fixture
def display():
    """An Xvfb display for a window test (its name, ``:N``); stopped after the test."""
    number = 90 + os.getpid() % 50
    proc = subprocess.Popen(
        ["Xvfb", f":{number}", "-screen", "0", "1400x900x24", "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    socket = Path(f"/tmp/.X11-unix/X{number}")
    deadline = time.monotonic() + 30  # a hang guard: Xvfb starts slowly on a busy machine
    while not socket.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    yield f":{number}"
    proc.terminate()
    proc.wait(5)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Under xdist, every worker starts on its share of the ``slow`` tests.

    ``--dist worksteal`` hands worker k the k-th of N equal contiguous blocks of
    the collection, and an idle worker steals from the end of another's queue.
    Each block here is its share of the slow tests (every N-th, in file order)
    followed by ordinary tests, so the long tests start first on every worker
    and no long test is left for the end, when the other worker has nothing to
    steal. Without xdist the order is left alone.
    """
    workers = int(getattr(config, "workerinput", {}).get("workercount", 1))
    if workers < 2:
        return
    slow = [item for item in items if item.get_closest_marker("slow")]
    if not slow or len(slow) > len(items) // workers:  # nothing to spread, or (-m slow) nothing else
        return
    fast = iter([item for item in items if not item.get_closest_marker("slow")])
    ordered: list[pytest.Item] = []
    left = len(items)
    for k in range(workers):
        size = left // (workers - k)  # as worksteal's first split: len(pending) // nodes remaining
        block = slow[k::workers]
        block += [next(fast) for _ in range(size - len(block))]
        ordered += block
        left -= size
    ordered += list(fast)  # none: the blocks add up to the collection
    assert sorted(map(id, ordered)) == sorted(map(id, items))
    items[:] = ordered
