#!/usr/bin/env python3
"""The shared rig graph of the fault-injection benchmark: sim_rig plus fault services.

    python benchmarks/fault_rig_host.py [--ros-args ...]   (started by fault_bench.Bench)

Hosts sim_rig's own composition (``superb_drivers.sim_rig.node.serve_rig``) in this process,
with the node ``fault_injector`` added (python-can's virtual bus is per process: the faults must
be sent from it): ``fault/daq_gap`` and ``fault/daq_malformed`` (std_srvs/Trigger),
``fault/daq_connected`` (std_srvs/SetBool) on the simulated DAQ, ``fault/can_malformed``
(Trigger: bad frames on the drives' virtual CAN bus), ``fault/drive_reboot`` (Trigger: drive 2
resets). The ROS arguments are sim_rig's parameters.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import can
from rclpy.node import Node
from rclpy.utilities import remove_ros_args
from std_srvs.srv import SetBool, Trigger
from superb_drivers.drive.bus import make_bus
from superb_drivers.sim.daq_frames import MALFORMED_KINDS
from superb_drivers.sim_rig.node import serve_rig

__all__ = ["FaultServices", "main"]


class FaultServices(Node):
    """The fault services on the rig ``rig`` (a ``sim_rig.SimRig``; its DAQ, its drives, and
    ``bus``, a bus of its own on the drives' virtual channel)."""

    def __init__(self, rig: Any, bus: can.BusABC) -> None:
        super().__init__("fault_injector")
        self.rig = rig
        self.daq = rig.components[0] if rig.components else None
        self.bus = bus
        self.create_service(Trigger, "fault/daq_gap", self._gap)
        self.create_service(Trigger, "fault/daq_malformed", self._daq_bad)
        self.create_service(SetBool, "fault/daq_connected", self._conn)
        self.create_service(Trigger, "fault/can_malformed", self._can_bad)
        self.create_service(Trigger, "fault/drive_reboot", self._reboot)

    def _reboot(self, _req: Any, res: Any) -> Any:
        self.rig.drives.drives[1].reboot()  # drive 2 resets on its own: boot-up sent
        res.success, res.message = True, "drive 2 rebooted"
        return res

    def _gap(self, _req: Any, res: Any) -> Any:
        self.daq.inject_gap(250)
        res.success, res.message = True, "250 samples lost at the DAQ"
        return res

    def _daq_bad(self, _req: Any, res: Any) -> Any:
        for kind in MALFORMED_KINDS:
            self.daq.inject_malformed(kind, 3)
        res.success, res.message = True, f"{3 * len(MALFORMED_KINDS)} malformed DAQ frames"
        return res

    def _conn(self, req: Any, res: Any) -> Any:
        (self.daq.reconnect if req.data else self.daq.disconnect)()
        res.success, res.message = True, "connected" if req.data else "disconnected"
        return res

    def _can_bad(self, _req: Any, res: Any) -> Any:
        frames = []
        for _ in range(5):  # heartbeat of drive 1 with 3 bytes, error frames: malformed
            frames.append(can.Message(arbitration_id=0x701, data=[5, 0, 0],
                                      is_extended_id=False))
            frames.append(can.Message(is_error_frame=True, is_extended_id=False))
            frames.append(can.Message(arbitration_id=0x6F0, data=[1, 2],  # unexpected
                                      is_extended_id=False))
        for f in frames:
            self.bus.send(f)
        res.success, res.message = True, "10 malformed + 5 unexpected frames sent"
        return res


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.parse_args(remove_ros_args(argv)[1:])  # --help; the rest are ROS arguments
    return serve_rig(argv, num_threads=4,
                     extend=lambda rig: [FaultServices(rig, make_bus("virtual", rig.channel))])


if __name__ == "__main__":
    sys.exit(main())
