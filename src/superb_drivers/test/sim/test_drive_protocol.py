"""Protocol-level tests of the simulated CiA 402 drive (sim.drive_protocol, sim.drive_pdo, hosted
by sim.drive.SimulatedDriveSet), driven by a plain canopen client."""

from __future__ import annotations

import struct
import time

import can
import canopen
import pytest
from superb_drivers.drive import cia402 as c
from superb_drivers.drive.cia402 import State
from superb_drivers.drive.units import COUNTS_PER_RAD

MASTER_ID = 0x7F


def state_of(node: canopen.RemoteNode) -> State:
    return c.decode_statusword(node.sdo[c.STATUSWORD].raw)


def drive_to_enabled(node: canopen.RemoteNode, wait) -> None:
    for cw, goal in ((c.CMD_SHUTDOWN, State.READY_TO_SWITCH_ON),
                     (c.CMD_SWITCH_ON, State.SWITCHED_ON),
                     (c.CMD_ENABLE_OPERATION, State.OPERATION_ENABLED)):
        node.sdo[c.CONTROLWORD].raw = cw
        wait(lambda g=goal: state_of(node) == g, 1.0, f"state {goal.value}")


def map_default_pdos(node: canopen.RemoteNode, event_timer_ms: int = 0) -> None:
    node.rpdo.read(from_od=True)
    node.tpdo.read(from_od=True)
    r1 = node.rpdo[1]
    r1.clear()
    r1.add_variable(c.TARGET_POSITION)
    r1.add_variable(c.TORQUE_OFFSET)
    r1.cob_id, r1.trans_type, r1.enabled, r1.event_timer = 0x201, 1, True, event_timer_ms
    r1.save()
    t1 = node.tpdo[1]
    t1.clear()
    for idx in (c.STATUSWORD, c.POSITION_ACTUAL, c.TORQUE_ACTUAL):
        t1.add_variable(idx)
    t1.cob_id, t1.trans_type, t1.enabled = 0x181, 1, True
    t1.save()


def test_boot_heartbeat_and_nmt(client, sim, node, wait):
    _net, log = client
    wait(lambda: log.with_id(0x701), 1.0, "boot-up of node 1")
    assert bytes(log.with_id(0x701)[0].data) == b"\x00"
    assert bytes(log.with_id(0x702)[0].data) == b"\x00"
    assert node.sdo[c.DEVICE_TYPE].raw & 0xFFFF == 402
    assert state_of(node) == State.SWITCH_ON_DISABLED
    node.sdo[c.PRODUCER_HEARTBEAT].raw = 10
    wait(lambda: any(bytes(m.data) == b"\x7f" for m in log.with_id(0x701)), 1.0,
         "pre-operational heartbeat")
    node.nmt.state = "OPERATIONAL"
    wait(lambda: bytes(log.with_id(0x701)[-1].data) == b"\x05", 1.0, "operational heartbeat")
    # reset node: boot-up again, power-on defaults restored
    node.sdo[c.FOLLOWING_ERROR_WINDOW].raw = 1234
    n_boot = sum(1 for m in log.with_id(0x701) if bytes(m.data) == b"\x00")
    node.nmt.send_command(0x81)
    wait(lambda: sum(1 for m in log.with_id(0x701) if bytes(m.data) == b"\x00") > n_boot, 1.0,
         "boot-up after reset")
    assert node.sdo[c.FOLLOWING_ERROR_WINDOW].raw == 52429


def test_state_machine_over_sdo(sim, node, wait):
    assert state_of(node) == State.SWITCH_ON_DISABLED
    node.sdo[c.MODES_OF_OPERATION].raw = c.MODE_CSP
    assert node.sdo[c.MODES_DISPLAY].raw == c.MODE_CSP
    node.sdo[c.CONTROLWORD].raw = c.CMD_ENABLE_OPERATION  # not allowed from SOD
    assert state_of(node) == State.SWITCH_ON_DISABLED
    drive_to_enabled(node, wait)
    node.sdo[c.CONTROLWORD].raw = c.CMD_DISABLE_OPERATION
    assert state_of(node) == State.SWITCHED_ON
    node.sdo[c.CONTROLWORD].raw = c.CMD_ENABLE_OPERATION
    assert state_of(node) == State.OPERATION_ENABLED
    node.sdo[c.CONTROLWORD].raw = c.CMD_QUICK_STOP
    # option 2 (default): ramp to rest, then SWITCH_ON_DISABLED on its own
    wait(lambda: state_of(node) == State.SWITCH_ON_DISABLED, 2.0, "end of the quick stop")


def test_sdo_aborts_and_survives(sim, node):
    cases = [
        (lambda: node.sdo.upload(0x5000, 0), 0x06020000),  # object does not exist
        (lambda: node.sdo.upload(c.IDENTITY, 9), 0x06090011),  # no subindex
        (lambda: node.sdo.download(c.STATUSWORD, 0, b"\x00\x00"), 0x06010002),  # read only
        (lambda: node.sdo.download(c.CONTROLWORD, 0, b"\x00\x00\x00\x00"), 0x06070010),  # size
        (lambda: node.sdo.download(c.MODES_OF_OPERATION, 0, b"\x03"), 0x06090030),  # range
        # device type is not PDO-mappable
        (lambda: node.sdo.download(0x1A00, 1, struct.pack("<I", 0x10000020)), 0x06040041),
    ]
    for k, (call, code) in enumerate(cases):
        with pytest.raises(canopen.SdoAbortedError) as err:
            call()
            pytest.fail(f"case {k} not aborted")
        assert err.value.code == code, k
    # more than 64 bits in one PDO
    for k, entry in enumerate((0x60640020, 0x606C0020, 0x60F40020), start=1):
        node.sdo[0x1A01][k].raw = entry
    with pytest.raises(canopen.SdoAbortedError) as err:
        node.sdo[0x1A01][0].raw = 3
    assert err.value.code == 0x06040042
    assert state_of(node) == State.SWITCH_ON_DISABLED  # still answering


def test_pdo_streaming_on_sync(client, sim, node, wait):
    net, log = client
    map_default_pdos(node)
    node.tpdo[2].read()
    node.tpdo[2].trans_type = 2  # every second SYNC
    node.tpdo[2].save()
    node.nmt.state = "OPERATIONAL"
    start1, start2 = len(log.with_id(0x181)), len(log.with_id(0x281))
    for _ in range(20):
        net.sync.transmit()
        time.sleep(0.001)
    wait(lambda: len(log.with_id(0x181)) - start1 >= 20, 1.0, "20 TPDO1")
    assert len(log.with_id(0x181)) - start1 == 20
    assert len(log.with_id(0x281)) - start2 == 10
    sw, pos, _tq = struct.unpack("<Hih", bytes(log.with_id(0x181)[-1].data))
    assert c.decode_statusword(sw) == State.SWITCH_ON_DISABLED
    assert pos == node.sdo[c.POSITION_ACTUAL].raw
    assert abs(pos / COUNTS_PER_RAD - sim.plant.position(0)) < 1e-5


def test_csp_follows_rpdo_setpoints(client, sim, node, wait):
    net, _log = client
    map_default_pdos(node)
    node.sdo[c.MODES_OF_OPERATION].raw = c.MODE_CSP
    node.sdo[c.COMM_CYCLE_PERIOD].raw = 1000
    node.nmt.state = "OPERATIONAL"
    drive_to_enabled(node, wait)
    q0 = sim.plant.position(0)
    target = q0 + 0.01
    steps = 200
    for k in range(1, steps + 1):
        q = q0 + (target - q0) * min(1.0, k / 100)
        net.send_message(0x201, struct.pack("<ih", round(q * COUNTS_PER_RAD), 0))
        net.sync.transmit()
        time.sleep(0.001)
    wait(lambda: sim.drives[0].stats.syncs >= steps, 2.0, "SYNCs processed")
    assert abs(sim.plant.position(0) - target) < 5e-4
    assert sim.drives[0].stats.rpdos == steps


def test_heartbeat_loss_stops_the_drive(client, sim, node, wait):
    net, log = client
    map_default_pdos(node)
    node.sdo[c.CONSUMER_HEARTBEAT][1].raw = (MASTER_ID << 16) | 50
    node.sdo[c.MODES_OF_OPERATION].raw = c.MODE_CSP
    hb = net.send_periodic(0x700 + MASTER_ID, b"\x05", 0.01)
    node.nmt.state = "OPERATIONAL"
    drive_to_enabled(node, wait)
    q0 = sim.plant.position(0)
    # move at 2 rad/s for 100 ms, then the master "dies": no heartbeat, no SYNC
    for k in range(1, 101):
        q = q0 + 2.0 * k * 1e-3
        net.send_message(0x201, struct.pack("<ih", round(q * COUNTS_PER_RAD), 0))
        net.sync.transmit()
        time.sleep(0.001)
    assert abs(sim.plant.velocity(0)) > 0.5
    hb.stop()
    wait(lambda: any(m.data[:2] == struct.pack("<H", c.EMCY_HEARTBEAT)
                     for m in log.with_id(0x81)), 1.0, "EMCY 0x8130")
    wait(lambda: state_of(node) == State.FAULT, 2.0, "FAULT after the fault reaction")
    assert abs(sim.plant.velocity(0)) < 0.05
    assert node.sdo[c.ERROR_CODE].raw == c.EMCY_HEARTBEAT


def test_following_error_emcy_and_fault_reset(client, sim, node, wait):
    net, log = client
    map_default_pdos(node)
    node.sdo[c.MODES_OF_OPERATION].raw = c.MODE_CSP
    node.sdo[c.FOLLOWING_ERROR_WINDOW].raw = 200  # about 1.2 mrad
    node.sdo[c.FOLLOWING_ERROR_TIMEOUT].raw = 1
    node.nmt.state = "OPERATIONAL"
    drive_to_enabled(node, wait)
    jump = sim.plant.position(0) + 0.05
    for _ in range(5):
        net.send_message(0x201, struct.pack("<ih", round(jump * COUNTS_PER_RAD), 0))
        net.sync.transmit()
        time.sleep(0.001)
    wait(lambda: any(m.data[:2] == struct.pack("<H", c.EMCY_FOLLOWING_ERROR)
                     for m in log.with_id(0x81)), 1.0, "EMCY 0x8611")
    wait(lambda: state_of(node) == State.FAULT, 2.0, "FAULT")
    sw = node.sdo[c.STATUSWORD].raw
    assert sw & c.SW_FOLLOWING_ERROR
    node.sdo[c.CONTROLWORD].raw = c.CMD_FAULT_RESET
    assert state_of(node) == State.SWITCH_ON_DISABLED
    wait(lambda: bytes(log.with_id(0x81)[-1].data[:2]) == b"\x00\x00", 1.0, "EMCY error reset")


def test_malformed_frames_are_survived(client, sim, node, wait):
    net, log = client
    map_default_pdos(node)
    node.nmt.state = "OPERATIONAL"
    bus = net.bus
    junk = [
        can.Message(arbitration_id=0x201, data=b"\x01\x02\x03", is_extended_id=False),  # short
        can.Message(arbitration_id=0x601, data=b"\x40\x41", is_extended_id=False),  # short SDO
        can.Message(arbitration_id=0x601, data=b"\xff" * 8, is_extended_id=False),  # bad ccs
        can.Message(arbitration_id=0x000, data=b"\x01", is_extended_id=False),  # short NMT
        can.Message(arbitration_id=0x701, data=b"", is_extended_id=False),
        can.Message(arbitration_id=0x123, data=b"garbage!", is_extended_id=False),
        can.Message(arbitration_id=0x12345, data=b"\x00", is_extended_id=True),
        can.Message(arbitration_id=0x601, is_remote_frame=True, is_extended_id=False),
        can.Message(arbitration_id=0x080, data=b"\x01\x02\x03\x04", is_extended_id=False),
    ]
    for msg in junk:
        bus.send(msg)
    wait(lambda: sim.drives[0].stats.bad_rpdos == 1, 1.0, "short RPDO detected")
    # the server answers the two bad SDO requests with aborts: let them pass before our own SDO
    wait(lambda: len([m for m in log.with_id(0x581) if m.data[0] == 0x80]) == 2, 1.0,
         "SDO aborts for the junk requests")
    wait(lambda: any(m.data[:2] == struct.pack("<H", 0x8210) for m in log.with_id(0x81)), 1.0,
         "EMCY 0x8210 (PDO length)")
    # still alive: SDO and SYNC-triggered TPDOs work
    assert state_of(node) == State.SWITCH_ON_DISABLED
    n = len(log.with_id(0x181))
    net.sync.transmit()
    wait(lambda: len(log.with_id(0x181)) > n, 1.0, "TPDO after junk")
