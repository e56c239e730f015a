"""Two "hosts" on one machine: two network namespaces joined by a veth link.

For topic-level tests of a graph split across machines (docs/lab-network.md): the rig host and
the lab host each get a network namespace of their own with only a loopback and one end of a
veth pair, addressed in a link-local /30 that exists only inside these two namespaces. Traffic
between them crosses the veth, where ``tc netem`` adds delay and loss (where the kernel has it) and
taking the link down makes a partition. Nothing is routed to or from the machine's own network.

Processes run in a namespace through ``ip netns exec NAME ...`` (:meth:`Host.prefix`, passed to
``RosGraph.start``/``run``); the calling thread can enter a namespace for a while
(:meth:`Host.entered`) so that a test's own rclpy node is created, and talks, from inside it.
:class:`TwoHosts` removes both namespaces (and with them the veth) when closed, also after a
failure; the processes in them must be stopped first (``RosGraph.close``).
"""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

CLONE_NEWNET = 0x40000000
#: link-local addresses of the two ends (169.254.0.0/16 is never routed; a /30 holds exactly two
#: hosts); they exist only inside the test's namespaces, so concurrent runs do not collide
RIG_ADDRESS, LAB_ADDRESS, PREFIX_LEN = "169.254.83.1", "169.254.83.2", 30


class NetnsUnavailable(RuntimeError):
    """Namespaces, the veth link or netem cannot be set up here (the test is skipped)."""


def missing_prerequisite() -> str | None:
    """Why two namespaces cannot be made on this machine, or None if they probably can."""
    if os.geteuid() != 0:
        return "network namespaces need root (ip netns add)"
    for tool in ("ip", "tc"):
        if shutil.which(tool) is None:
            return f"no '{tool}' command (iproute2: apt-get install iproute2)"
    return None


def _run(*cmd: str) -> str:
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=20,
                          stdin=subprocess.DEVNULL, check=False)
    if done.returncode != 0:
        raise NetnsUnavailable(f"'{' '.join(cmd)}' failed: {done.stderr.strip()}")
    return done.stdout


@dataclass
class Host:
    """One namespace: its name, its end of the veth and that end's address."""

    name: str
    dev: str
    address: str

    def prefix(self) -> list[str]:
        """Command prefix that runs a program inside this namespace."""
        return ["ip", "netns", "exec", self.name]

    def ip(self, *args: str) -> str:
        return _run("ip", "-n", self.name, *args)

    def netem(self, *args: str) -> None:
        """Replace the root qdisc of this host's veth end (its outgoing traffic) by netem."""
        _run("tc", "-n", self.name, "qdisc", "replace", "dev", self.dev, "root", "netem", *args)

    def clear_netem(self) -> None:
        qdiscs = _run("tc", "-n", self.name, "qdisc", "show", "dev", self.dev)
        if "netem" in qdiscs:
            _run("tc", "-n", self.name, "qdisc", "del", "dev", self.dev, "root")

    def counters(self) -> dict[str, int]:
        """rx/tx bytes and packets of this host's veth end."""
        info = json.loads(self.ip("-s", "-j", "link", "show", "dev", self.dev))[0]
        stats = info["stats64"]
        return {f"{d}_{k}": int(stats[d][k]) for d in ("rx", "tx") for k in ("bytes", "packets")}

    @contextmanager
    def entered(self) -> Iterator[None]:
        """The calling thread in this namespace for the block: sockets it (and the threads it
        starts) opens belong here. Only the calling thread moves (setns is per thread)."""
        libc = ctypes.CDLL(None, use_errno=True)
        own = os.open("/proc/thread-self/ns/net", os.O_RDONLY)
        try:
            target = os.open(f"/run/netns/{self.name}", os.O_RDONLY)
            try:
                if libc.setns(target, CLONE_NEWNET) != 0:
                    err = ctypes.get_errno()
                    raise NetnsUnavailable(f"setns into {self.name}: {os.strerror(err)}")
            finally:
                os.close(target)
            try:
                yield
            finally:
                if libc.setns(own, CLONE_NEWNET) != 0:
                    err = ctypes.get_errno()
                    raise RuntimeError(f"setns back to the own namespace: {os.strerror(err)}")
        finally:
            os.close(own)


@dataclass
class Outage:
    """A link outage in progress (:meth:`TwoHosts.start_outage`)."""

    popen: subprocess.Popen

    def done(self) -> bool:
        return self.popen.poll() is not None

    def times(self) -> tuple[float, float]:
        """(down, up) in system time (time.time()), once :meth:`done`."""
        out, err = self.popen.communicate(timeout=20)
        stamps = [float(x) for x in out.split()]
        if self.popen.returncode != 0 or len(stamps) != 2:
            raise NetnsUnavailable(f"the outage failed: {err.strip()}")
        return stamps[0], stamps[1]

    def stop(self) -> None:
        if not self.done():
            self.popen.kill()
        self.popen.communicate(timeout=20)


class TwoHosts:
    """Namespaces ``<tag>-rig`` and ``<tag>-lab`` joined by a veth link; a context manager.

    ``shape`` / ``partition`` / ``heal`` act on both directions (netem shapes what a veth end
    sends, so each end gets the same discipline; a partition takes both ends down).
    """

    def __init__(self, tag: str | None = None) -> None:
        tag = tag or f"sb2h{os.getpid()}"
        if len(tag) > 12:  # interface names are at most 15 characters
            raise ValueError(f"tag {tag!r} longer than 12 characters")
        self.rig = Host(f"{tag}-rig", f"{tag}r", RIG_ADDRESS)
        self.lab = Host(f"{tag}-lab", f"{tag}l", LAB_ADDRESS)
        self._created: list[str] = []
        self._netem_missing: str | None = None

    @property
    def hosts(self) -> tuple[Host, Host]:
        return self.rig, self.lab

    def create(self) -> TwoHosts:
        reason = missing_prerequisite()
        if reason:
            raise NetnsUnavailable(reason)
        try:
            for host in self.hosts:
                _run("ip", "netns", "add", host.name)
                self._created.append(host.name)
            _run("ip", "link", "add", self.rig.dev, "netns", self.rig.name, "type", "veth",
                 "peer", "name", self.lab.dev, "netns", self.lab.name)
            for host in self.hosts:
                host.ip("addr", "add", f"{host.address}/{PREFIX_LEN}", "dev", host.dev)
                host.ip("link", "set", "lo", "up")
                host.ip("link", "set", host.dev, "up")
        except BaseException:
            self.close()
            raise
        return self

    def netem_missing(self) -> str | None:
        """Why ``shape`` cannot work here (netem is a kernel qdisc, sch_netem), or None."""
        if self._netem_missing is None:
            try:
                self.rig.netem("delay", "0ms")
                self.rig.clear_netem()
                self._netem_missing = ""
            except NetnsUnavailable as exc:
                self._netem_missing = f"this kernel has no netem qdisc (sch_netem): {exc}"
        return self._netem_missing or None

    def shape(self, delay_ms: float, jitter_ms: float = 0.0, loss_pct: float = 0.0) -> None:
        """Delay (uniformly +- jitter, which also reorders) and random loss in both directions
        (netem; see :meth:`netem_missing`)."""
        args = ["delay", f"{delay_ms:g}ms"]
        if jitter_ms:
            args.append(f"{jitter_ms:g}ms")
        if loss_pct:
            args += ["loss", f"{loss_pct:g}%"]
        for host in self.hosts:
            host.netem(*args)

    def clear_shaping(self) -> None:
        """No delay, no loss."""
        for host in self.hosts:
            host.clear_netem()

    def partition(self) -> None:
        """Cut the link: both veth ends down (a pulled cable; works without netem)."""
        for host in self.hosts:
            host.ip("link", "set", host.dev, "down")

    def start_outage(self, seconds: float) -> Outage:
        """Cut the link for ``seconds`` in a process of its own, at real-time priority where
        allowed (``chrt``): the outage's length is a test's input and must not stretch with the
        machine's load. :meth:`Outage.times` gives when the link went down and up again."""
        steps = [f"ip -n {h.name} link set {h.dev} down" for h in self.hosts]
        steps += ["date +%s.%N", f"sleep {seconds:g}"]
        steps += [f"ip -n {h.name} link set {h.dev} up" for h in self.hosts]
        steps += ["date +%s.%N"]
        cmd = ["sh", "-c", "; ".join(steps)]
        if shutil.which("chrt") and os.geteuid() == 0:
            cmd = ["chrt", "-f", "50", *cmd]
        return Outage(subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                       text=True, stdin=subprocess.DEVNULL))

    def heal(self) -> None:
        """Both ends up again (the kernel restores the /30's route with the link)."""
        for host in self.hosts:
            host.ip("link", "set", host.dev, "up")

    def close(self) -> None:
        """Delete the namespaces (their veth ends go with them). Idempotent."""
        errors = []
        for name in reversed(self._created):
            done = subprocess.run(["ip", "netns", "del", name], capture_output=True, text=True,
                                  timeout=20, stdin=subprocess.DEVNULL, check=False)
            if done.returncode != 0 and "No such file" not in done.stderr:
                errors.append(f"ip netns del {name}: {done.stderr.strip()}")
        self._created.clear()
        if errors:
            raise RuntimeError("; ".join(errors))

    def pids(self) -> list[int]:
        """Processes still running in either namespace."""
        out = []
        for name in self._created:
            done = subprocess.run(["ip", "netns", "pids", name], capture_output=True, text=True,
                                  timeout=20, stdin=subprocess.DEVNULL, check=False)
            out += [int(p) for p in done.stdout.split()]
        return out

    def __enter__(self) -> TwoHosts:
        return self.create()

    def __exit__(self, *_exc: object) -> None:
        self.close()
