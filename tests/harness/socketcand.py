"""Simulated drives behind a socketcand daemon: a drive bus that drive_node does not count as
simulated, without CAN hardware or the vcan kernel module.

drive_node joins it with python-can's own ``socketcand`` interface (``interface:=socketcand
channel:=can0``; the daemon's address in python-can's ``CAN_CONFIG`` environment variable), the
interface of a CAN adapter behind a socketcand host (https://github.com/linux-can/socketcand):
for drive_node that is a real bus (``superb_drivers.drive.bus.is_simulated_bus`` is false), so
every rule of a real bus applies, while the drives on the far end are the project's simulated
drives. :class:`SocketcandDaemon` speaks the daemon's side of the socketcand protocol in raw
mode (``< hi >``, ``< open can0 >``, ``< rawmode >``, then ``< send ID LEN B0 B1 ... >`` from
the client and ``< frame ID SECS.USECS DATA >`` to it) for one client at a time and relays the
frames to a local python-can bus; the CANopen traffic itself is untouched.

Run as a script it hosts the plant and the simulated drives on that local bus:
``python tests/harness/socketcand.py --port-file FILE`` (the chosen TCP port is written to FILE).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Any

import can

CHANNEL = "can0"


def drive_node_environment(port: int) -> dict[str, str]:
    """The environment that points python-can's socketcand interface at the daemon."""
    return {"CAN_CONFIG": json.dumps({"host": "127.0.0.1", "port": port})}


def drive_node_bus_params() -> list[str]:
    """drive_node's ``--ros-args`` for the daemon's bus."""
    return ["-p", "interface:=socketcand", "-p", f"channel:={CHANNEL}"]


def start_daemon(graph: Any, workdir: Path) -> tuple[Any, int]:
    """This module's script (the simulated drives behind the daemon) as a process of ``graph``
    (a :class:`tests.harness.ros_graph.RosGraph`, stopped at its teardown); (process, port)."""
    import subprocess

    from tests.harness.ros_graph import ManagedProcess

    port_file = workdir / f"socketcand-{len(graph.processes)}.port"
    log_path = graph.log_dir / f"{len(graph.processes):02d}-socketcand.log"
    with open(log_path, "wb") as log_file:
        popen = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--port-file", str(port_file)],
            stdout=log_file, stderr=subprocess.STDOUT, env=graph.env, start_new_session=True,
            stdin=subprocess.DEVNULL)
    proc = ManagedProcess("socketcand", popen, log_path)
    graph.processes.append(proc)
    graph.wait_until(lambda: port_file.is_file() and port_file.read_text().strip(), 60,
                     "the socketcand daemon's port")
    return proc, int(port_file.read_text())


def frame_text(msg: can.Message) -> str:
    """A frame as the daemon sends it to its client."""
    ident = f"{msg.arbitration_id:08X}" if msg.is_extended_id else f"{msg.arbitration_id:03X}"
    stamp = msg.timestamp or time.time()
    return f"< frame {ident} {stamp:.6f} {bytes(msg.data).hex().upper()} >"


def parse_send(text: str) -> can.Message | None:
    """``< send ID LEN B0 B1 ... >`` (bytes in hex, unpadded) -> a frame; None if it is not
    one."""
    parts = text.strip("<> ").split()
    if len(parts) < 3 or parts[0] != "send":
        return None
    ident, length = parts[1], int(parts[2], 16)
    data = bytes(int(b, 16) for b in parts[3:3 + length])
    return can.Message(arbitration_id=int(ident, 16), is_extended_id=len(ident) > 3,
                       data=data, dlc=len(data), timestamp=time.time())


class SocketcandDaemon:
    """The daemon's side of socketcand (raw mode) for one client at a time (module doc)."""

    def __init__(self, local_bus: can.BusABC, host: str = "127.0.0.1", port: int = 0) -> None:
        self.bus = local_bus
        self._server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._server.bind((host, port))
        self._server.listen(1)
        self.port = int(self._server.getsockname()[1])
        self._client: socket.socket | None = None
        self._relaying = threading.Event()  # the client's handshake is over
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._serve, daemon=True, name="scd-accept"),
                         threading.Thread(target=self._from_bus, daemon=True, name="scd-bus")]
        for t in self._threads:
            t.start()

    def _serve(self) -> None:
        self._server.settimeout(0.2)
        while not self._stop.is_set():
            try:
                conn, _ = self._server.accept()
            except (TimeoutError, OSError):
                continue
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self._lock:
                self._client = conn
            try:
                self._session(conn)
            except OSError:
                pass
            finally:
                with self._lock:
                    self._client = None
                self._relaying.clear()
                with contextlib.suppress(OSError):
                    conn.close()

    def _session(self, conn: socket.socket) -> None:
        conn.sendall(b"< hi >")
        buf = ""
        while not self._stop.is_set():
            chunk = conn.recv(4096)
            if not chunk:
                return
            buf += chunk.decode("ascii")
            while ">" in buf:
                end = buf.index(">") + 1
                text, buf = buf[:end].strip(), buf[end:]
                if text.startswith("< open ") or text == "< rawmode >":
                    conn.sendall(b"< ok >")
                    continue
                msg = parse_send(text)
                if msg is None:
                    continue
                # the client's first frame: its handshake is over (python-can reads each
                # answer of the handshake on its own, a frame must not arrive with one)
                self._relaying.set()
                self.bus.send(msg)

    def _from_bus(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.bus.recv(0.2)
            except can.CanError:
                continue
            if msg is None or not self._relaying.is_set():
                continue
            with self._lock:
                conn = self._client
            if conn is not None:
                with contextlib.suppress(OSError):
                    conn.sendall(frame_text(msg).encode("ascii"))

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=1.0)
        with contextlib.suppress(OSError):
            self._server.close()


def main(argv: list[str] | None = None) -> int:
    root = Path(__file__).resolve().parents[2]
    sys.path.insert(0, str(root))
    from superb_common.stop_signal import StopSignal
    from superb_drivers.drive.bus import make_bus
    from superb_drivers.sim.drive import SimulatedDriveSet
    from superb_drivers.sim.plant import make_plant
    from superb_drivers.sim_rig.node import start_q0
    from superb_kinematics.params import load_params

    ap = argparse.ArgumentParser(
        prog="socketcand.py", description="The plant and simulated CiA 402 drives behind a "
        "socketcand daemon (raw mode) on 127.0.0.1: drive_node joins with interface:=socketcand "
        f"channel:={CHANNEL} and CAN_CONFIG='{{\"host\": \"127.0.0.1\", \"port\": PORT}}'.")
    ap.add_argument("--port-file", required=True, help="the TCP port is written there")
    ap.add_argument("--start-pose", default="psi_2", help="psi_1, psi_2 or 'th1,th2' deg")
    ns = ap.parse_args(argv)
    params = load_params("superb")
    plant = make_plant(params, "balanced", start_q0(params, ns.start_pose))
    channel = f"superb_socketcand_{id(plant)}"
    # (drive_node on a bus it does not count as simulated runs on the wall clock: so do these)
    drives: Any = SimulatedDriveSet(plant, make_bus("virtual", channel), (1, 2),
                                    clock="wall").start()
    daemon = SocketcandDaemon(make_bus("virtual", channel))
    Path(ns.port_file).write_text(str(daemon.port), encoding="utf-8")
    print(f"socketcand: simulated drives 1, 2 on {CHANNEL} at 127.0.0.1:{daemon.port}",
          flush=True)
    try:
        with StopSignal() as stop:
            while not stop.event.wait(0.5):
                pass
    finally:
        daemon.close()
        drives.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
