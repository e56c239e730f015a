"""The two-host harness itself (tests/harness/netns.py): link, partition, heal, clean-up.

No ROS: one UDP datagram between the namespaces shows whether the link carries traffic.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from collections.abc import Iterator

import pytest

from tests.harness.netns import NetnsUnavailable, TwoHosts, missing_prerequisite
from tests.harness.ros_graph import wait_until

PORT = 47999
#: one datagram to the rig host's address; prints what came back (or "none" after 1 s)
ECHO_CLIENT = (
    "import socket, sys\n"
    "s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.settimeout(1.0)\n"
    "try:\n"
    "    s.sendto(b'ping', (sys.argv[1], int(sys.argv[2]))); print(s.recv(16).decode())\n"
    "except OSError as exc:\n"
    "    print('none', exc)\n"
)
ECHO_SERVER = (
    "import socket, sys\n"
    "s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n"
    "s.bind((sys.argv[1], int(sys.argv[2])))\n"
    "print('ready', flush=True); s.settimeout(20.0)\n"
    "for _ in range(10):  # bounded; killed by the test\n"
    "    data, peer = s.recvfrom(16); s.sendto(b'pong', peer)\n"
)


@pytest.fixture
def hosts() -> Iterator[TwoHosts]:
    reason = missing_prerequisite()
    if reason:
        pytest.skip(reason)
    pair = TwoHosts(tag=f"sbnt{os.getpid() % 100000}")
    try:
        pair.create()
    except NetnsUnavailable as exc:
        pytest.skip(str(exc))
    try:
        yield pair
    finally:
        pair.close()


def ping(hosts: TwoHosts) -> str:
    done = subprocess.run([*hosts.lab.prefix(), sys.executable, "-c", ECHO_CLIENT,
                           hosts.rig.address, str(PORT)], capture_output=True, text=True,
                          timeout=20, check=False)
    return done.stdout.strip()


def test_link_partition_heal_and_clean_up(hosts: TwoHosts) -> None:
    server = subprocess.Popen([*hosts.rig.prefix(), sys.executable, "-c", ECHO_SERVER,
                               hosts.rig.address, str(PORT)], stdout=subprocess.PIPE, text=True)
    try:
        assert server.stdout is not None and server.stdout.readline().strip() == "ready"
        assert ping(hosts) == "pong"
        hosts.partition()
        assert ping(hosts).startswith("none")
        hosts.heal()
        assert ping(hosts) == "pong"
        outage = hosts.start_outage(0.3)  # timed in a process of its own (real-time priority)
        wait_until(outage.done, 20, "the outage", None)
        down, up = outage.times()
        assert 0.3 <= up - down < 0.4
        assert ping(hosts) == "pong"
        counters = hosts.lab.counters()
        assert counters["tx_packets"] >= 2 and counters["rx_packets"] >= 2
        assert server.pid in hosts.pids()
    finally:
        server.kill()
        server.wait()
    # the rig host's address exists only inside the namespaces
    with pytest.raises(OSError):
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM).bind((hosts.rig.address, 0))
    with hosts.lab.entered():
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        probe.bind((hosts.lab.address, 0))  # inside the lab host it is there
        probe.close()
    names = [h.name for h in hosts.hosts]
    hosts.close()
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True,
                            check=False).stdout
    assert not any(name in listed for name in names)
