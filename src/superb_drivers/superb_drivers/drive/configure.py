"""Start-up configuration of one drive (NMT reset, SDO writes, PDO mapping): see docs/drives.md.

NMT reset node and boot-up, device type check (CiA 402), rated torque and encoder resolution
read over SDO, configuration written over SDO (heartbeat producer/consumer, communication cycle
period, interpolation period, CSP mode, following error window, software position limits, max
torque, quick stop deceleration and option code, fault reaction option code, abort connection
option, optional servo gains), PDO mapping written over SDO with the canopen PDO API. Before
anything is written: the servo gains only with an EDS that declares their manufacturer objects
(0x2000-0x2002), and the velocity limit only up to the drive's max motor speed (0x6080, read
when the EDS has it). The PDO layouts mapped here are packed and unpacked directly by the cyclic
paths (:data:`RPDO1`, :data:`TPDO1`, :data:`TPDO2`).
"""

from __future__ import annotations

import logging
import math
import struct
import threading

import canopen

from superb_drivers.drive import cia402 as c
from superb_drivers.drive.clock import MasterClock
from superb_drivers.drive.config import MasterConfig
from superb_drivers.drive.eds import default_eds_path
from superb_drivers.drive.frames import FrameMonitor
from superb_drivers.drive.sdo import SdoAccess
from superb_drivers.drive.state import AxisStatus, DriveError
from superb_drivers.drive.units import INT32_MAX, INT32_MIN, nm_to_permille

LOG = logging.getLogger(__name__)

#: the manufacturer objects ``servo_gains`` writes (REAL32 Kp, Kd, Ki of the project's EDS)
SERVO_GAIN_OBJECTS = (c.SERVO_KP, c.SERVO_KD, c.SERVO_KI)
MAX_MOTOR_SPEED = 0x6080  # rpm (CiA 402), optional: read when the EDS declares it

# the PDO layouts mapped by map_pdos, packed/unpacked directly in the 1 kHz paths (the generic
# canopen variable access per object costs more than the rest of the cycle); what each frame
# costs of the bus: docs/drives.md, "The bus: frames, rates and load"
RPDO1 = struct.Struct("<ih")  # target position 0x607A (i32), torque offset 0x60B2 (i16)
TPDO1 = struct.Struct("<Hi")  # statusword 0x6041 (u16), position actual 0x6064 (i32); every SYNC
TPDO2 = struct.Struct("<ih")  # velocity actual 0x606C (i32), torque actual 0x6077 (i16)
#: TPDO2's synchronous transmission type: sent at every TPDO2_EVERY-th SYNC (velocity and torque
#: are held in between), so that the 1 kHz cycle fits in half of a 1 Mbit/s bus
TPDO2_EVERY = 10


def node_id(node: canopen.RemoteNode) -> int:
    """The id of a node of this master (canopen types it optional: ours are created with one)."""
    nid = node.id
    if nid is None:
        raise DriveError("a drive node without a node id")
    return nid


class DriveConfigurator:
    """Brings one drive after another from power-on defaults to the master's configuration."""

    def __init__(self, config: MasterConfig, network: canopen.Network, sdo: SdoAccess,
                 monitor: FrameMonitor, clock: MasterClock) -> None:
        """``clock``: the master's (its heartbeat watch starts at the configuration)."""
        self.clock = clock
        self.config = config
        self.network = network
        self.sdo = sdo
        self.monitor = monitor

    def reset(self, node: canopen.RemoteNode) -> None:
        """NMT reset node (power-on defaults) and wait for its boot-up message."""
        booted = threading.Event()
        cob = 0x700 + node_id(node)

        def on_bootup(can_id: int, data: bytearray, timestamp: float) -> None:
            if len(data) == 1 and data[0] == 0:
                booted.set()

        self.network.subscribe(cob, on_bootup)
        try:
            node.nmt.send_command(0x81)
            if not booted.wait(self.config.boot_timeout):
                LOG.warning("no boot-up from node %d; trying SDO anyway", node.id)
        finally:
            self.network.unsubscribe(cob, on_bootup)

    def configure(self, axis: AxisStatus, node: canopen.RemoteNode
                  ) -> tuple[canopen.pdo.PdoMap, canopen.pdo.PdoMap]:
        """Write the configuration and the PDO mapping; fill ``axis`` with what the drive
        reports. Returns TPDO1 and TPDO2 as mapped, for the caller's feedback callbacks."""
        cfg = self.config
        self.check_servo_gains(node)
        r = self.sdo.read
        dtype = int(r(node, c.DEVICE_TYPE))
        if dtype & 0xFFFF != 402:
            raise DriveError(f"node {node.id}: device type 0x{dtype:08X} is not CiA 402")
        axis.rated_torque = float(r(node, c.RATED_TORQUE)) / 1000.0
        inc = int(r(node, c.ENCODER_RESOLUTION, 1))
        rev = int(r(node, c.ENCODER_RESOLUTION, 2))
        axis.counts_per_rad = inc / rev / (2 * math.pi)
        cpr = axis.counts_per_rad
        self.check_max_motor_speed(axis, node)
        w = self.sdo.write
        w(node, c.PRODUCER_HEARTBEAT, None, round(cfg.drive_heartbeat_period * 1000))
        w(node, c.CONSUMER_HEARTBEAT, 1,
          (cfg.master_node_id << 16) | round(cfg.drive_consumer_timeout * 1000))
        w(node, c.COMM_CYCLE_PERIOD, None, round(cfg.sync_period * 1e6))
        # 0x60C2: the CSP interpolation period, value x 10^index s (the SYNC period in ms)
        w(node, c.INTERPOLATION_PERIOD, 1, round(cfg.sync_period * 1e3))
        w(node, c.INTERPOLATION_PERIOD, 2, -3)
        # a lost master heartbeat or RPDO deadline: the drive faults (0x6007 = 1), and its fault
        # reaction (0x605E = 2) ramps down on the quick-stop ramp; a quick stop (0x605A = 6)
        # ramps down on the same ramp and holds the axis in QUICK STOP ACTIVE until disabled
        w(node, c.ABORT_CONNECTION_OPTION, None, 1)
        w(node, c.QUICK_STOP_OPTION, None, c.QUICK_STOP_OPTION_HOLD)
        w(node, c.FAULT_REACTION_OPTION, None, c.FAULT_REACTION_QUICK_STOP_RAMP)
        w(node, c.MODES_OF_OPERATION, None, c.MODE_CSP)
        w(node, c.FOLLOWING_ERROR_WINDOW, None, round(cfg.drive_following_error_window * cpr))
        w(node, c.FOLLOWING_ERROR_TIMEOUT, None, round(cfg.drive_following_error_timeout * 1000))
        w(node, c.MAX_TORQUE, None,
          min(65535, max(0, nm_to_permille(cfg.max_torque, axis.rated_torque))))
        w(node, c.QUICK_STOP_DECELERATION, None, round(cfg.quick_stop_deceleration * cpr))
        lim = cfg.limits.get(axis.joint_name)
        if lim is not None:
            w(node, c.SOFTWARE_POSITION_LIMIT, 1, max(INT32_MIN, round(lim.position_min * cpr)))
            w(node, c.SOFTWARE_POSITION_LIMIT, 2, min(INT32_MAX, round(lim.position_max * cpr)))
        if cfg.servo_gains is not None:
            for index, value in zip((c.SERVO_KP, c.SERVO_KD, c.SERVO_KI), cfg.servo_gains,
                                    strict=True):
                w(node, index, None, float(value))
        with self.sdo.pdo_mapping(node):
            tpdos = self.map_pdos(node)
        axis.statusword = int(r(node, c.STATUSWORD))
        axis.state = c.decode_statusword(axis.statusword)
        axis.position = int(r(node, c.POSITION_ACTUAL)) / cpr
        axis.position_setpoint = axis.position
        axis.heartbeat_time = self.clock.now()
        axis.heartbeat_ok = True
        return tpdos

    def eds_name(self) -> str:
        """The EDS the drives' object dictionary comes from (``MasterConfig.eds`` or the
        package's)."""
        return str(self.config.eds or default_eds_path())

    def check_servo_gains(self, node: canopen.RemoteNode) -> None:
        """Refuse ``servo_gains`` unless the EDS in use declares 0x2000-0x2002: they are the
        project's own manufacturer objects, another vendor's drive may have nothing (an SDO
        abort half-way through the configuration) or something else at those indices."""
        if self.config.servo_gains is None:
            return
        od = node.object_dictionary
        missing = [f"0x{i:04X}" for i in SERVO_GAIN_OBJECTS if i not in od]
        if missing:
            raise DriveError(
                f"node {node.id}: servo_gains write the manufacturer objects 0x2000-0x2002 "
                f"(position loop Kp, Kd, Ki, REAL32), which the EDS {self.eds_name()} does not "
                f"declare ({', '.join(missing)} missing): set servo_gains to [0] (the drive "
                "keeps its own gains) or use an EDS that declares them")

    def check_max_motor_speed(self, axis: AxisStatus, node: canopen.RemoteNode) -> None:
        """Refuse a velocity limit above the drive's max motor speed (0x6080, when the EDS has
        it): the drive would clip a profile the master checked against the higher limit."""
        lim = self.config.limits.get(axis.joint_name)
        if lim is None or MAX_MOTOR_SPEED not in node.object_dictionary:
            return
        rpm = float(self.sdo.read(node, MAX_MOTOR_SPEED))
        cap = rpm * 2 * math.pi / 60.0
        if lim.velocity > cap:
            raise DriveError(
                f"node {node.id}: velocity_limit {lim.velocity:g} rad/s is above the drive's "
                f"max motor speed (0x6080: {rpm:g} rpm = {cap:.2f} rad/s): lower velocity_limit")

    def map_pdos(self, node: canopen.RemoteNode
                 ) -> tuple[canopen.pdo.PdoMap, canopen.pdo.PdoMap]:
        """RPDO1 (setpoints, every SYNC, with the RPDO deadline), RPDO2 (the controlword, sent
        by the master's stop only: no deadline), TPDO1 (statusword, position: every SYNC), TPDO2
        (velocity, torque: every ``TPDO2_EVERY``-th SYNC). Returns TPDO1, TPDO2."""
        nid = node_id(node)
        node.rpdo.read(from_od=True)
        node.tpdo.read(from_od=True)
        r1 = node.rpdo[1]
        r1.clear()
        r1.add_variable(c.TARGET_POSITION)
        r1.add_variable(c.TORQUE_OFFSET)
        r1.cob_id, r1.trans_type, r1.enabled = 0x200 + nid, 1, True
        r1.event_timer = round(self.config.rpdo_deadline * 1000)
        r2 = node.rpdo[2]
        r2.clear()
        r2.add_variable(c.CONTROLWORD)
        r2.cob_id, r2.trans_type, r2.enabled = 0x300 + nid, 1, True
        r2.event_timer = 0
        t1 = node.tpdo[1]
        t1.clear()
        t1.add_variable(c.STATUSWORD)
        t1.add_variable(c.POSITION_ACTUAL)
        t1.cob_id, t1.trans_type, t1.enabled = 0x180 + nid, 1, True
        t2 = node.tpdo[2]
        t2.clear()
        t2.add_variable(c.VELOCITY_ACTUAL)
        t2.add_variable(c.TORQUE_ACTUAL)
        t2.cob_id, t2.trans_type, t2.enabled = 0x280 + nid, TPDO2_EVERY, True
        for m in (r1, r2, t1, t2):
            m.save()
        self.monitor.expect_pdo(t1.cob_id, TPDO1.size)
        self.monitor.expect_pdo(t2.cob_id, TPDO2.size)
        return t1, t2
