"""Punctuality of the 1 kHz drive cycle and tracking of a thesis-style 8 G single-actuator
S-curve, with and without the model feedforward in the CiA 402 torque offset (0x60B2).

Layout (default, ``--layout processes``), as on the rig: the production drive master in its
cyclic process (``superb_drivers.drive.remote.CyclicMaster``: SCHED_FIFO where permitted, as
drive_node runs it), the simulated drives and plant in another process (``sim_drives --p2p``,
a point-to-point socket link), this process in the role of drive_node. ``--layout single``: the
former layout, master and simulated drives lock-stepped in this one process (for comparison).

Actuator 1 is locked (thesis protocol); actuator 2 moves theta2 150 -> 120 deg at theta1 = 45
deg (superb_kinematics.profiles.plan_single_actuator, 8 G peak tip acceleration) and back,
alternately without and with feedforward, until ``--cycles`` SYNC cycles have been measured.
``--load N`` starts N busy processes competing for the cores meanwhile.

Figures: bus_load_fraction (the modelled load of the 1 kHz cycle on the 1 Mbit/s bus: every
frame the master's bus sent and received, timed with exact bit stuffing and arbitration
(drive.bus_timing), as the fraction of each SYNC cycle the bus was busy: p50, p99, max over
the measured cycles, the mean load at the nominal 1 ms, and the same with every frame at its
worst-case stuffing);
lost_sync_cycles; the setpoint period (intervals between SYNC frames sent) p50, p99,
p999, max; lateness (how late cycles ran past their due time); the tracking error
|setpoint - actual| of every cycle of the moves, with and without feedforward: RMS, p99 and max,
and their ratios (the maximum is the machine's longest stall); CPU (cores) of the cyclic
process, of this process and of the simulated drives. The machine's floor: the same figures of
a bare Python loop of 1 ms at the same priority under the same load, run just before (a
virtual machine's host adds latency no scheduling inside it removes), and the ratio of the two
p99s.

    python benchmarks/drive_tracking.py --load 2 --cycles 10000 --json
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import psutil
from bench_output import print_result

if TYPE_CHECKING:
    from superb_drivers.drive.front import DriveMasterFront

BUSY_LOOP = "while True: pass"
#: the machine's floor: a bare Python loop of 1 ms under the same scheduling, nothing else in it
FLOOR_LOOP = """
import json, sys, time
from superb_drivers.drive.realtime import make_realtime
make_realtime(int(sys.argv[1]))
n, T = int(sys.argv[2]), 1e-3
sent = []
due = time.monotonic() + T
for _ in range(n):
    d = due - time.monotonic()
    if d > 0:
        time.sleep(d)
    sent.append(time.monotonic())
    due += T
print(json.dumps([b - a for a, b in zip(sent, sent[1:])]))
"""
CYCLE_PRIORITY = 80  # SCHED_FIFO of the cyclic process (drive_node's default)
# the simulated drives, above the master: hardware answers whatever the host does
DEVICE_PRIORITY = 90


@dataclass
class Rig:
    master: DriveMasterFront
    processes: dict[str, psutil.Process]


@contextlib.contextmanager
def busy_load(n: int) -> Iterator[list[subprocess.Popen[bytes]]]:
    """``n`` processes each spinning a core (default scheduler), ended on exit."""
    procs = [subprocess.Popen([sys.executable, "-c", BUSY_LOOP]) for _ in range(n)]
    try:
        yield procs
    finally:
        for p in procs:
            p.kill()
        for p in procs:
            p.wait(timeout=5)


@contextlib.contextmanager
def processes_rig(cfg: Any, workdir: str, priority: int) -> Iterator[Rig]:
    from superb_drivers.drive.cyclic_messages import BusSpec
    from superb_drivers.drive.remote import CyclicMaster

    sock = os.path.join(workdir, "can.sock")
    sim = subprocess.Popen(
        [sys.executable, "-c", "import sys; from superb_drivers.sim_rig.drives import "
         "main; sys.exit(main())", "--p2p", "--socket", sock,
         "--locked", "actuator_1", "--realtime", str(DEVICE_PRIORITY if priority else 0)],
        stdout=subprocess.DEVNULL)
    master = CyclicMaster(cfg, BusSpec("unix-p2p", sock), priority=priority)
    try:
        master.start()
        yield Rig(master, {"cyclic_process": psutil.Process(master.cycle_pid),
                           "node": psutil.Process(), "sim_drives": psutil.Process(sim.pid)})
    finally:
        master.close()
        sim.terminate()
        sim.wait(timeout=10)


@contextlib.contextmanager
def single_rig(cfg: Any, params: Any, q0: tuple[float, float]) -> Iterator[Rig]:
    from superb_drivers.drive.bus import make_bus
    from superb_drivers.drive.master import DriveMaster
    from superb_drivers.sim.drive import SimulatedDriveSet
    from superb_drivers.sim.plant import make_plant

    sys.setswitchinterval(5e-4)
    channel = f"bench_{time.monotonic_ns()}"
    plant = make_plant(params, "balanced", q0)
    sim = SimulatedDriveSet(plant, make_bus("virtual", channel), (1, 2)).start()
    master = DriveMaster(cfg, make_bus("virtual", channel), lock_actuator=plant.set_locked)
    try:
        master.start()
        yield Rig(master, {"node": psutil.Process()})
    finally:
        master.close()
        sim.stop()


def floor_periods(priority: int, cycles: int) -> np.ndarray:
    """Periods of the bare loop (FLOOR_LOOP) run now, in a process of its own."""
    out = subprocess.run([sys.executable, "-c", FLOOR_LOOP, str(priority), str(cycles)],
                         capture_output=True, text=True, check=True, timeout=cycles * 0.01 + 30)
    return np.array(json.loads(out.stdout))


def cpu_seconds(procs: dict[str, psutil.Process]) -> dict[str, float]:
    out = {}
    for name, p in procs.items():
        t = p.cpu_times()
        out[name] = t.user + t.system
    return out


def measured_bus_load(master: DriveMasterFront, period: float, since: float) -> dict[str, Any]:
    """The modelled load of the master's bus over the measured cycles (every frame its bus sent
    and received since ``since``, unix s; drive.bus_load): the busy fraction of each SYNC cycle
    (p50, p99, max), the mean load at the nominal ``period`` (the bits of all cycles over
    cycles x period), and the same with every frame at its worst-case stuffing."""
    return master.bus_load(period, since).as_dict()


def run(ns: argparse.Namespace) -> dict[str, Any]:
    from superb_drivers.drive.limits import model_axis_limits, resample
    from superb_drivers.drive.master import MasterConfig
    from superb_kinematics.params import load_params
    from superb_kinematics.profiles import plan_single_actuator

    params = load_params("superb")
    start = np.radians([45.0, 150.0])
    goal = np.radians([45.0, 120.0])
    moves = [plan_single_actuator(params, 2, a, b, peak_tip_accel_g=ns.peak_g)
             for a, b in ((start, goal), (goal, start))]
    l1, l2 = model_axis_limits(params)
    cfg = MasterConfig(limits={"actuator_1": l1, "actuator_2": l2}, following_error_limit=0.2,
                       drive_following_error_window=0.5)
    trajs = {ff: [resample(["actuator_2"], tr.t - tr.t[0], tr.q[:, 1:2],
                           tr.tau_ff[:, 1:2] if ff else None, cfg.sync_period) for tr in moves]
             for ff in (False, True)}
    errors: dict[bool, list[float]] = {False: [], True: []}  # every cycle's, rad
    with contextlib.ExitStack() as stack:
        workdir = stack.enter_context(tempfile.TemporaryDirectory(prefix="drive_tracking_"))
        if ns.layout == "processes":
            rig = stack.enter_context(processes_rig(cfg, workdir, ns.priority))
        else:
            from superb_kinematics.kinematics import q_from_theta

            q0 = tuple(float(v) for v in q_from_theta(params, start))
            rig = stack.enter_context(single_rig(cfg, params, q0))  # type: ignore[arg-type]
        master = rig.master
        master.set_lock("actuator_1", True, True)
        master.command(1, ["actuator_2"])
        master.wait_cycles(100)
        stack.enter_context(busy_load(ns.load))
        time.sleep(0.5)  # the load is running
        floor = floor_periods(ns.priority, ns.cycles) if ns.floor else None
        lost0, cycles0 = master.lost_sync_cycles, master.snapshot().cycles
        cpu0, t0 = cpu_seconds(rig.processes), time.monotonic()
        wall0 = time.time()
        moves_done = 0
        while master.snapshot().cycles - cycles0 < ns.cycles or moves_done < 4:
            ff = (moves_done // 2) % 2 == 1
            run_ = master.start_profile(trajs[ff][moves_done % 2])
            if not run_.done.wait(30.0):
                raise RuntimeError("profile did not finish")
            if not run_.success:
                raise RuntimeError(f"profile failed: {run_.message}")
            errors[ff].extend(run_.errors)
            master.wait_cycles(100)  # settle
            moves_done += 1
            print(f"[drive_tracking] {master.snapshot().cycles - cycles0} / {ns.cycles} "
                  "cycles", file=sys.stderr, flush=True)
        wall = time.monotonic() - t0
        cpu1 = cpu_seconds(rig.processes)
        cycles = master.snapshot().cycles - cycles0
        lost = master.lost_sync_cycles - lost0
        periods = master.sync_periods(last=cycles)
        lateness = master.sync_lateness(last=cycles)
        realtime = master.realtime
        bus_load = measured_bus_load(master, cfg.sync_period, since=wall0)
    tracking = {name: {"max": float(np.max(e)), "rms": float(np.sqrt(np.mean(np.square(e)))),
                       "p99": float(np.percentile(e, 99))}
                for name, e in (("without_feedforward", errors[False]),
                                ("with_feedforward", errors[True]))}
    nominal = cfg.sync_period
    pct = {q: float(np.percentile(periods, q)) for q in (50, 99, 99.9)}
    floor_figures = {}
    if floor is not None:
        fp99 = float(np.percentile(floor, 99))
        floor_figures = {"floor_period_p50_s": float(np.percentile(floor, 50)),
                         "floor_period_p99_s": fp99,
                         "floor_period_max_s": float(floor.max()),
                         "setpoint_period_p99_over_floor": pct[99] / fp99}
    return {
        "layout": ns.layout, "load_processes": ns.load, "cpu_count": os.cpu_count(),
        "realtime": realtime,
        "profile": {"dof": 2, "theta_start_deg": [45.0, 150.0],
                    "theta_goal_deg": [45.0, 120.0], "peak_tip_accel_g": ns.peak_g,
                    "duration_s": float(moves[0].duration), "moves": moves_done},
        "sync_cycles_measured": int(cycles),
        "lost_sync_cycles": int(lost),
        "setpoint_period_nominal_s": nominal,
        "setpoint_period_p50_s": pct[50], "setpoint_period_p99_s": pct[99],
        "setpoint_period_p999_s": pct[99.9], "setpoint_period_max_s": float(periods.max()),
        "setpoint_period_p99_ratio": pct[99] / nominal,
        "lateness_p50_s": float(np.percentile(lateness, 50)),
        "lateness_p99_s": float(np.percentile(lateness, 99)),
        "lateness_max_s": float(lateness.max()),
        "tracking_error_rad": tracking,
        # without / with feedforward: RMS and p99 (the maximum is the machine's longest stall)
        "feedforward_reduction_factor": {
            k: tracking["without_feedforward"][k] / tracking["with_feedforward"][k]
            if tracking["with_feedforward"][k] > 0 else float("inf")
            for k in ("rms", "p99", "max")},
        "cpu_cores": {name: round((cpu1[name] - cpu0[name]) / wall, 3) for name in cpu1},
        "bus_load_fraction": bus_load,
        **floor_figures,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--peak-g", type=float, default=8.0, help="peak tip acceleration, g")
    parser.add_argument("--cycles", type=int, default=3000,
                        help="SYNC cycles to measure (moves are repeated until then)")
    parser.add_argument("--load", type=int, default=0, metavar="N",
                        help="busy processes competing for the cores meanwhile")
    parser.add_argument("--layout", choices=("processes", "single"), default="processes",
                        help="processes: cyclic process + sim_drives (as drive_node); single: "
                        "master and simulated drives in this process (the former layout)")
    parser.add_argument("--priority", type=int, default=CYCLE_PRIORITY,
                        help="SCHED_FIFO priority of the cyclic process (0: none)")
    parser.add_argument("--no-floor", dest="floor", action="store_false",
                        help="skip the machine's floor (a bare 1 ms loop at the same priority "
                        "and load, run just before)")
    ns = parser.parse_args(argv)
    res = run(ns)
    print_result(res, ns.json, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
