"""CPU of the simulated drives' sub-steps: the fused loop against the drives' own servo loops.

Usage: source scripts/env.sh && python benchmarks/sim_substeps.py [--json] [--cycles N]
       [--repeats R]

Two simulated drive sets (the plant, two CiA 402 drives enabled in CSP over SDO, on virtual
buses of their own) follow the same motion (both axes, a cosine of 0.3 rad and a sine of 0.1 rad
at 1 kHz setpoints), cycled by this thread: ``reference`` steps the plant with each drive's own
servo loop per sub-step (``Plant.step`` with ``substeps.torques_of``), ``fused`` with
``substeps.step_drives``, the path the simulated drives take. Each figure is the thread CPU time
of the plant step alone per 1 ms cycle (10 sub-steps), the best of ``--repeats`` interleaved
repeats (the machine is shared); ``ratio`` = reference / fused. ``identical``: both sets ended
in bit-identical plant states. Goal (issue 23): the sub-steps of a cycle within 35 us.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import can
import canopen

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from superb_drivers.drive import cia402 as c
from superb_drivers.drive.eds import default_eds_path
from superb_drivers.drive.units import COUNTS_PER_RAD
from superb_drivers.sim.drive import SimulatedDriveSet
from superb_drivers.sim.plant import make_plant
from superb_drivers.sim.substeps import step_drives, torques_of

from tests.harness.ros_graph import wait_until

T = 1e-3


def enabled_set(channel: str) -> tuple[SimulatedDriveSet, canopen.Network]:
    """Two simulated drives, operational and enabled in CSP through their SDO servers."""
    net = canopen.Network(can.Bus(interface="virtual", channel=channel))
    net.connect()
    sim = SimulatedDriveSet(make_plant("superb", "balanced"),
                            can.Bus(interface="virtual", channel=channel), (1, 2),
                            free_run=False).start()
    nodes = []
    for nid in (1, 2):
        rn = canopen.RemoteNode(nid, str(default_eds_path()))
        net.add_node(rn)
        rn.nmt.state = "OPERATIONAL"
        nodes.append(rn)
    wait_until(lambda: all(d.node.nmt.state == "OPERATIONAL" for d in sim.drives), 5.0,
               "operational", None)
    for rn in nodes:
        rn.sdo[c.MODES_OF_OPERATION].raw = c.MODE_CSP
        for cw, goal in ((c.CMD_SHUTDOWN, c.State.READY_TO_SWITCH_ON),
                         (c.CMD_SWITCH_ON, c.State.SWITCHED_ON),
                         (c.CMD_ENABLE_OPERATION, c.State.OPERATION_ENABLED)):
            rn.sdo[c.CONTROLWORD].raw = cw
            wait_until(lambda g=goal, n=rn: c.decode_statusword(
                n.sdo[c.STATUSWORD].raw) == g, 2.0, goal.value, None)
    return sim, net


def cycle_cost(sim: SimulatedDriveSet, fused: bool, k0: int, cycles: int,
               q0: tuple[float, float]) -> float:
    """Thread CPU seconds of the plant steps of ``cycles`` cycles (targets set beforehand)."""
    plant = sim.plant
    drives = (sim.drives[0], sim.drives[1])
    spent = 0.0
    for k in range(k0, k0 + cycles):
        target = (q0[0] + 0.3 * (1 - math.cos(k * 0.01)), q0[1] - 0.1 * math.sin(k * 0.02))
        for d, q in zip(drives, target, strict=True):
            d._store(c.TARGET_POSITION, 0, round(q * COUNTS_PER_RAD))
            d.begin_cycle(T, True)
        start = time.thread_time()
        if fused:
            step_drives(plant, drives, T)
        else:
            plant.step(torques_of(drives, plant.substep), T)
        spent += time.thread_time() - start
    return spent


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--cycles", type=int, default=2000, help="1 ms cycles per repeat")
    parser.add_argument("--repeats", type=int, default=5, help="interleaved repeats")
    ns = parser.parse_args()
    sets = {name: enabled_set(f"bench-substeps-{name}") for name in ("reference", "fused")}
    q0 = tuple(sets["fused"][0].plant._q)
    best = {name: math.inf for name in sets}
    for r in range(ns.repeats):
        for name, (sim, _net) in sets.items():
            with sim._lock:
                spent = cycle_cost(sim, name == "fused", r * ns.cycles, ns.cycles, q0)  # type: ignore[arg-type]
            best[name] = min(best[name], spent / ns.cycles)
        print(f"repeat {r + 1}/{ns.repeats}", file=sys.stderr)
    plants = [sets[n][0].plant for n in sets]
    identical = all((p._t, p._q, p._qd, p._qdd) == (plants[0]._t, plants[0]._q, plants[0]._qd,
                                                   plants[0]._qdd) for p in plants)
    for sim, net in sets.values():
        sim.stop()
        net.disconnect()
    result = {"cycles": ns.cycles, "repeats": ns.repeats,
              "reference_us_per_cycle": round(best["reference"] * 1e6, 1),
              "fused_us_per_cycle": round(best["fused"] * 1e6, 1),
              "ratio": round(best["reference"] / best["fused"], 2), "identical": identical}
    if ns.json:
        print(json.dumps(result, indent=2))
    else:
        for key, value in result.items():
            print(f"{key:24s} {value}")
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
