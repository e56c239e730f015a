"""Simulated devices for ``commission --sim``: the simulated drives and DAQ of the simulated rig
in this process, each on a private python-can virtual channel, so that the check can be seen
to pass without hardware (python-can's virtual bus works only inside one process).

The drives are ``sim.drive.SimulatedDriveSet`` on a plant at rest (no SYNC: the check never
starts one, and the plant is not free-run), the DAQ ``sim.daq.SimulatedDaq`` at rest at the
plant's pose, with the cells of the ``as_built`` overlays (their ``cell_gains``,
``cell_offsets_n`` and lever arm; docs/identification.md) when given. ``known_load`` is the
known-load check on the simulated DAQ: it applies the load itself, and the rest levels at
calibration are the simulated rods' pre-tension. Like ``sim_rig``'s relaxed timeouts, the
heartbeat check allows 1 s between two heartbeats on the shared, often overloaded machine (the
real-bus bound is drive_node's ``drive_heartbeat_timeout``, 0.2 s), and master_watchdog allows
the drives 0.5 s beyond their consumer time and RPDO deadline (``watchdog_margin``, 0.05 s on a
real bus).
"""

from __future__ import annotations

import itertools
import os
import time
from dataclasses import replace
from typing import TYPE_CHECKING

import can

from superb_drivers.commissioning.settings import DaqSettings, DriveSettings

if TYPE_CHECKING:
    from superb_drivers.commissioning.daq import KnownLoad
    from superb_drivers.sim.daq import SimulatedDaq
    from superb_drivers.sim.drive import SimulatedDriveSet

SIM_HEARTBEAT_TIMEOUT = 1.0  # s, as sim_rig's relaxed_timeouts
SIM_WATCHDOG_MARGIN = 0.5  # s
_CHANNELS = itertools.count()


class SimulatedDevices:
    """Simulated drives and DAQ at rest on private virtual channels (a context manager)."""

    def __init__(self, node_ids: tuple[int, ...] = (1, 2), eds: str | None = None,
                 drives: bool = True, daq: bool = True, build: str = "balanced",
                 as_built: str | list[str] | None = None) -> None:
        tag = f"{os.getpid()}-{next(_CHANNELS)}-{time.monotonic_ns()}"
        self.drive_channel = f"commission-drives-{tag}"
        self.daq_channel = f"commission-daq-{tag}"
        self.node_ids = node_ids
        self.eds = eds or None
        self.build = build
        self.as_built = as_built
        self._want_drives, self._want_daq = drives, daq
        self.drives: SimulatedDriveSet | None = None  # once started
        self.daq: SimulatedDaq | None = None

    def start(self) -> SimulatedDevices:
        from superb_drivers.sim.daq import SimDaqConfig, SimulatedDaq
        from superb_drivers.sim.drive import SimulatedDriveSet
        from superb_drivers.sim.motion import sine_motion
        from superb_drivers.sim.plant import make_plant

        plant = make_plant("superb", self.build)
        if self._want_drives:
            bus = can.Bus(interface="virtual", channel=self.drive_channel)
            # (the drives' own clock: the check times their watchdogs on the wall clock)
            self.drives = SimulatedDriveSet(plant, bus, self.node_ids, eds=self.eds,
                                            free_run=False, clock="wall").start()
        if self._want_daq:
            rest = [float(q) for q in plant.state().q]  # at rest at the plant's pose
            self.daq = SimulatedDaq(sine_motion(rest), SimDaqConfig(build=self.build),
                                    channel=self.daq_channel)
            if self.as_built:
                from superb_drivers.sim.as_built import load_rig_params

                self.daq.apply_as_built_cells(load_rig_params("superb", self.as_built).params)
            self.daq.start()
        return self

    def stop(self) -> None:
        if self.daq is not None:
            self.daq.stop()
            self.daq = None
        if self.drives is not None:
            self.drives.stop()
            self.drives = None

    def __enter__(self) -> SimulatedDevices:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def drive_settings(self, base: DriveSettings) -> DriveSettings:
        """``base`` on the simulated drives' channel."""
        return replace(base, interface="virtual", channel=self.drive_channel,
                       eds_path=self.eds or base.eds_path,
                       drive_heartbeat_timeout=max(base.drive_heartbeat_timeout,
                                                   SIM_HEARTBEAT_TIMEOUT),
                       watchdog_margin=max(base.watchdog_margin, SIM_WATCHDOG_MARGIN))

    def daq_settings(self, base: DaqSettings) -> DaqSettings:
        """``base`` on the simulated DAQ's channel (its id, CAN FD, no bit rates)."""
        from superb_drivers.sim.daq import SimDaqConfig

        return replace(base, interface="virtual", channel=self.daq_channel, fd=True,
                       bitrate=0, data_bitrate=0,
                       arbitration_id=SimDaqConfig().arbitration_id)

    def known_load(self, wrench: tuple[float, float, float] = (10.0, 10.0, 0.0)) -> KnownLoad:
        """The known-load check on the simulated DAQ: it puts ``wrench`` (Fx, Fy N, Mz N m
        about the reference point; the default loads the y cell with 10 N, each x cell with
        5 N) on the base; the rest levels at calibration are the nominal rod pre-tension
        (``SimDaqConfig.preload_n``), so an as-built ``cell_offsets_n`` shows as an offset."""
        from superb_drivers.commissioning.daq import KnownLoad
        from superb_drivers.sim.daq import SimDaqConfig

        daq = self.daq
        if daq is None:
            raise RuntimeError("known_load needs the simulated DAQ (started, daq=True)")
        p0, p1, p2 = SimDaqConfig().preload_n
        return KnownLoad(wrench=wrench, apply=lambda: daq.apply_load(wrench),
                         remove=lambda: daq.apply_load(None), rest_n=(p0, p1, p2))
