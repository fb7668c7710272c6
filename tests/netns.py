"""Machines for multi-host tests: network namespaces made by the test, a hub joined to each host by a veth pair.
Addresses only ever exist inside these namespaces, so nothing reaches the host's own network; every namespace
(and the veth pairs with it) is deleted afterwards. Skips, with the reason, where the host forbids namespaces."""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
import uuid
from collections.abc import Iterator

import pytest

from conftest import ROOT


def sh(*cmd: str) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True)


@contextlib.contextmanager
def namespaces(net: str, hub: str, hosts: tuple[str, ...]) -> Iterator[dict[str, str]]:
    """{name: namespace} for `hub` and each of `hosts`; host i is `{net}.{i}.2`, the hub `{net}.{i}.1` on its side."""
    if shutil.which("ip") is None:
        pytest.skip("iproute2 (ip) is not installed")
    tag = uuid.uuid4().hex[:6]
    names = {name: f"h{name[:3]}{tag}" for name in (hub, *hosts)}
    probe = sh("ip", "netns", "add", names[hub])
    if probe.returncode != 0:
        pytest.skip(f"this host forbids network namespaces: {probe.stderr.strip()}")
    made = [names[hub]]
    try:
        sh("ip", "netns", "exec", names[hub], "ip", "link", "set", "lo", "up")
        for i, host in enumerate(hosts, start=1):
            ns = names[host]
            assert sh("ip", "netns", "add", ns).returncode == 0
            made.append(ns)
            a, b = f"vr{i}{tag}", f"vh{i}{tag}"
            for cmd in (["ip", "link", "add", a, "type", "veth", "peer", "name", b],
                        ["ip", "link", "set", a, "netns", names[hub]],
                        ["ip", "link", "set", b, "netns", ns],
                        ["ip", "-n", names[hub], "addr", "add", f"{net}.{i}.1/24", "dev", a],
                        ["ip", "-n", ns, "addr", "add", f"{net}.{i}.2/24", "dev", b],
                        ["ip", "-n", names[hub], "link", "set", a, "up"],
                        ["ip", "-n", ns, "link", "set", b, "up"],
                        ["ip", "-n", ns, "link", "set", "lo", "up"]):
                r = sh(*cmd)
                assert r.returncode == 0, f"{' '.join(cmd)}: {r.stderr}"
        yield names
    finally:
        for ns in made:  # the veth pairs go with their namespaces
            sh("ip", "netns", "del", ns)


def in_ns(ns: str, *argv: str, **kw) -> subprocess.Popen:
    """`python ARGV` inside namespace `ns`, from the worktree, output piped."""
    return subprocess.Popen(["ip", "netns", "exec", ns, sys.executable, *argv], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=kw.pop("stderr", subprocess.PIPE), text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONPATH": str(ROOT)}, **kw)
