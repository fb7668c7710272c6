"""Who else is on the bus: the nodes whose liveliness token is up, a wait for one of them, and a wait for a
subscriber to a key before publishing on it (a message put before anyone subscribes is gone)."""

from __future__ import annotations

import time
from collections.abc import Iterable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from bridge.node import Node

POLL_S = 0.05
JOIN_TIMEOUT_S = 5.0  # how long a replay waits for a listener before it replays anyway


def live_peers(node: Node, name: str = "*", timeout_s: float = 1.0) -> set[str]:
    """Names of the other nodes of this rig (of this testbed instance) whose liveliness token matches `name` now."""
    replies = node.session.liveliness().get(node.keys.alive(name), timeout=timeout_s)
    parts = [node.keys.alive_parts(str(r.ok.key_expr)) for r in replies if r.ok is not None]
    # a node of a testbed instance counts only its own instance's nodes (and standalone tools) as peers
    names = {n for n, inst in parts if not (node.instance and inst and inst != node.instance)}
    return names - {node.name}


def wait_for_peer(node: Node, name: str = "*", timeout_s: float = 10.0) -> bool:
    """Until another node matching `name` is alive (True), or `timeout_s` has passed (False)."""
    end = time.monotonic() + timeout_s
    while True:
        if live_peers(node, name, timeout_s=min(1.0, max(0.1, end - time.monotonic()))):
            return True
        if time.monotonic() >= end:
            return False
        time.sleep(POLL_S)


def wait_for_subscribers(node: Node, keys: Iterable[str], timeout_s: float = 10.0, settle_s: float = 0.3) -> bool:
    """Declare the publishers of `keys`, then wait until one of them has a matching subscriber and no further one
    has matched for `settle_s` (True), or `timeout_s` has passed (False if none matched). Zenoh reports a match once
    the subscriber's declaration has reached this session, which a peer's liveliness token alone does not promise;
    a peer's declarations arrive one by one, so the first match alone does not say that all of them are in."""
    publishers = [node.publisher(k) for k in keys]
    end = time.monotonic() + timeout_s
    matched, since = 0, time.monotonic()
    while True:
        n, now = sum(p.matching_status.matching for p in publishers), time.monotonic()
        if n != matched:
            matched, since = n, now
        if matched and now - since >= settle_s:
            return True
        if now >= end:
            return matched > 0
        time.sleep(POLL_S)
