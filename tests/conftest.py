"""Shared fixtures: private Zenoh deployments on loopback (random ports, multicast scouting off) and `hil` runs."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

import pytest
import zenoh

from bridge import Deployment, Node, free_loopback_port

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = ROOT / "test-artifacts"


@pytest.fixture
def endpoint() -> str:
    """A fresh loopback endpoint nobody listens on yet."""
    return f"tcp/127.0.0.1:{free_loopback_port()}"


@pytest.fixture
def deployment(endpoint: str) -> Deployment:
    """The embedded deployment, with a private rendezvous so tests never meet another run's nodes."""
    return Deployment(rendezvous=endpoint)


@pytest.fixture
def make_node(deployment: Deployment) -> Callable[..., Node]:
    """Open nodes on the test's private bus; all are closed at teardown."""
    nodes: list[Node] = []

    def make(name: str, **kw) -> Node:
        node = Node(name, kw.pop("deployment", deployment), **kw)
        nodes.append(node)
        return node

    yield make
    for n in reversed(nodes):
        n.close()


def hil_argv(*args: str) -> list[str]:
    return [sys.executable, "-m", "bridge.cli", *args]


def run_hil(*args: str, timeout: float = 60, **kw) -> subprocess.CompletedProcess:
    """Run `hil ARGS` to completion in a child process."""
    return subprocess.run(hil_argv(*args), capture_output=True, text=True, timeout=timeout, cwd=ROOT, **kw)


_SPAWNED: list[subprocess.Popen] = []


def spawn_hil(*args: str, **kw) -> subprocess.Popen:
    """Start `hil ARGS` in a child process (the caller stops it; one that a failed test leaves behind is killed
    at the test's teardown)."""
    proc = subprocess.Popen(hil_argv(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            **kw)
    _SPAWNED.append(proc)
    return proc


@pytest.fixture(autouse=True)
def _no_child_left() -> None:
    """No `hil` child outlives its test, whatever the test did before it failed."""
    yield
    while _SPAWNED:
        proc = _SPAWNED.pop()
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)


def wait_for(pred: Callable[[], object], timeout: float = 10.0, every: float = 0.05) -> object:
    """Poll `pred` until it is truthy; fail the test with the timeout otherwise."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(every)
    raise AssertionError(f"condition not met within {timeout} s")


def put_raw(node: Node | zenoh.Session, key: str, payload: bytes, **kw) -> None:
    """Raw bytes on the bus, as any client can put them, but reliable as the testbed's publishers are: a bare
    put's default congestion control drops what a busy machine cannot send at once."""
    session = node.session if isinstance(node, Node) else node
    session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK, **kw)


def linked(node: Node, *keys: str, timeout: float = 10.0) -> None:
    """Until a subscriber of each of `keys` has reached `node`'s session: a message put before then is gone
    (declared after both sessions opened, a subscription reaches the other side some time later)."""
    wait_for(lambda: all(node.publisher(k).matching_status.matching for k in keys), timeout=timeout)


@pytest.fixture(scope="session")
def artifacts() -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS


os.environ.setdefault("PYTHONUNBUFFERED", "1")
