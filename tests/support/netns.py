"""Test hosts as Linux network namespaces (iproute2), joined by veth links to one switch.

``with Hosts(3) as net:`` makes namespaces ``<tag>h0`` .. ``<tag>h2`` and a switch namespace
``<tag>sw`` holding a bridge; host ``i`` reaches it through a veth pair (``<tag>e<i>`` in the host,
``<tag>p<i>`` on the bridge) and has address ``net.addr(i)`` in a private /24 that exists only
inside these namespaces (the machine's own network never sees it). ``net.exec_prefix(i)`` runs a
command on host ``i``; ``net.cut(i)`` takes its link down (the host is cut off; its processes keep
running). Everything is deleted on exit, also when the test fails; namespaces left behind by a
test process that was killed are swept the next time (their names carry the creator's pid).

Fast DDS uses shared memory between processes of one machine even across namespaces, so tests
run the nodes with ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``: only then does traffic cross the links.
"""
from __future__ import annotations

import functools
import itertools
import os
import random
import re
import shutil
import subprocess

_counter = itertools.count()
_STALE = re.compile(r"^cl(\d+)[a-z](?:sw|h\d)$")


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    r = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=20)
    if check and r.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {r.stderr.strip() or r.returncode}")
    return r


@functools.lru_cache(maxsize=1)
def unavailable() -> str | None:
    """Why network-namespace hosts cannot be made here (None if they can)."""
    if shutil.which("ip") is None:
        return ("iproute2's `ip` is not installed (apt-get install iproute2; .ci/run installs "
                "it when it runs as root)")
    probe = f"cl{os.getpid()}zh0"
    r = _ip("netns", "add", probe, check=False)
    if r.returncode != 0:
        return (f"cannot create network namespaces (`ip netns add`: {r.stderr.strip()}); "
                f"needs root, or CAP_SYS_ADMIN and CAP_NET_ADMIN")
    try:
        r = _ip("-n", probe, "link", "add", "clprobe0", "type", "veth", "peer", "name",
                "clprobe1", check=False)
        if r.returncode != 0:
            return f"cannot create veth links (`ip link add ... type veth`: {r.stderr.strip()})"
    finally:
        _ip("netns", "del", probe, check=False)
    return None


def sweep_stale() -> None:
    """Delete namespaces this module made in test processes that no longer exist."""
    r = _ip("netns", "list", check=False)
    for line in r.stdout.splitlines():
        name = line.split()[0] if line.split() else ""
        m = _STALE.match(name)
        if m and not os.path.exists(f"/proc/{m.group(1)}"):
            _ip("netns", "del", name, check=False)


class Hosts:
    def __init__(self, count: int, multicast: bool = True) -> None:
        if not 1 <= count <= 10:
            raise ValueError("1 to 10 hosts")
        self.count, self.multicast = count, multicast
        self.tag = f"cl{os.getpid()}{'abcdefghijklmnopqrstuvwxyz'[next(_counter) % 26]}"
        self.switch = f"{self.tag}sw"
        self.hosts = [f"{self.tag}h{i}" for i in range(count)]
        self.subnet = f"10.{random.randint(16, 250)}.{random.randint(1, 250)}"
        self._made: list[str] = []

    def addr(self, i: int) -> str:
        return f"{self.subnet}.{i + 1}"

    def link(self, i: int) -> str:
        """The name of host ``i``'s interface."""
        return f"{self.tag}e{i}"

    def exec_prefix(self, i: int) -> list[str]:
        return ["ip", "netns", "exec", self.hosts[i]]

    def __enter__(self) -> "Hosts":
        sweep_stale()
        try:
            self._make()
        except BaseException:
            self.close()
            raise
        return self

    def _make(self) -> None:
        sw, br = self.switch, f"{self.tag}br"
        _ip("netns", "add", sw)
        self._made.append(sw)
        _ip("-n", sw, "link", "add", br, "type", "bridge", "mcast_snooping", "0")
        _ip("-n", sw, "link", "set", br, "up")
        for i, host in enumerate(self.hosts):
            _ip("netns", "add", host)
            self._made.append(host)
            inner, port = self.link(i), f"{self.tag}p{i}"
            _ip("-n", sw, "link", "add", port, "type", "veth", "peer", "name", inner,
                "netns", host)
            _ip("-n", sw, "link", "set", port, "master", br, "up")
            _ip("-n", host, "addr", "add", f"{self.addr(i)}/24", "dev", inner)
            _ip("-n", host, "link", "set", "lo", "up")
            _ip("-n", host, "link", "set", inner, "up")
            if self.multicast:  # DDS discovery's multicast goes out on the link
                _ip("-n", host, "route", "add", "224.0.0.0/4", "dev", inner)

    def cut(self, i: int) -> None:
        """Take host ``i``'s link down: it is cut off from every other host."""
        _ip("-n", self.hosts[i], "link", "set", self.link(i), "down")

    def restore(self, i: int) -> None:
        _ip("-n", self.hosts[i], "link", "set", self.link(i), "up")
        if self.multicast:
            _ip("-n", self.hosts[i], "route", "replace", "224.0.0.0/4", "dev", self.link(i))

    def traffic(self, i: int) -> dict[str, int]:
        """Bytes host ``i`` has sent and received over its link."""
        import json
        info = json.loads(_ip("-j", "-s", "-n", self.hosts[i], "link", "show", "dev",
                              self.link(i)).stdout)[0]["stats64"]
        return {"tx_bytes": int(info["tx"]["bytes"]), "rx_bytes": int(info["rx"]["bytes"])}

    def close(self) -> None:
        for name in reversed(self._made):
            _ip("netns", "del", name, check=False)
        self._made.clear()

    def __exit__(self, *exc: object) -> None:
        self.close()
