"""The simulated DAQ, read back through the production CAN FD backend and pipeline (no ROS):
on a python-can virtual bus (CanFdDaq), and in blocks on the UNIX-socket link of the simulated
devices (sim.daq_link -> loadcell.stream.StreamDaq)."""

from __future__ import annotations

import itertools
import tempfile
import time
from pathlib import Path

import can
import numpy as np
import pytest
from superb_drivers.loadcell.backend import CanFdDaq
from superb_drivers.loadcell.calibration import default_calibration
from superb_drivers.loadcell.pipeline import LoadCellPipeline
from superb_drivers.loadcell.stream import StreamDaq
from superb_drivers.sim.daq import SimDaqConfig, SimulatedDaq
from superb_drivers.sim.daq_link import DaqLink
from superb_drivers.sim.modes import StructuralMode
from superb_drivers.sim.motion import CallableMotion

_CHANNELS = itertools.count()
Q0 = np.array([0.3, 2.2])


class ManualClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def wrench_model(gain: float = 0.0):
    """Stand-in reaction model: fx = gain * qdd_1 (keeps these tests independent of the model)."""

    def fn(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        out = np.zeros((len(q), 3))
        out[:, 0] = gain * qdd[:, 0]
        return out

    return fn


LINKS = ("virtual", "unix-blocks")


def rig(motion, cfg: SimDaqConfig, reactions=None, link: str = "virtual"):
    """The DAQ and its reader on ``link``: a virtual bus (frame by frame) or the UNIX-socket
    link of the simulated devices (in blocks)."""
    clock = ManualClock()
    ch = f"test-sim-{next(_CHANNELS)}"
    daq_link = None
    if link == "unix-blocks":
        path = str(Path(tempfile.mkdtemp(prefix="superb_daq_")) / "daq.sock")
        daq_link = DaqLink(path)
    sim = SimulatedDaq(CallableMotion(motion, clock=clock), cfg, channel=ch,
                       reactions=reactions or wrench_model(), link=daq_link)
    if daq_link is None:
        rx: CanFdDaq | StreamDaq = CanFdDaq(interface="virtual", channel=ch)
        sim._bus = can.Bus(interface="virtual", channel=ch, preserve_timestamps=True)
        rx.start()
    else:
        rx = StreamDaq(daq_link.path)
        rx.start()
        deadline = time.monotonic() + 5.0
        while daq_link.client_count < 1 and time.monotonic() < deadline:
            time.sleep(0.01)  # the link's accept thread takes the reader on
        assert daq_link.client_count == 1
    sim._t_start = 0.0
    pipe = LoadCellPipeline(default_calibration())
    return sim, rx, pipe, clock


def run_for(sim, rx, pipe, clock, seconds: float, step: float = 0.05):
    blocks = []
    for _ in range(round(seconds / step)):
        clock.t += step
        sim.step()
    # frames are delivered through the reader thread: wait until all arrived
    deadline = time.monotonic() + 5.0
    while pipe.stats.frames + sum(pipe.stats.rejected.values()) < sim.frames_sent \
            and time.monotonic() < deadline:
        blocks += pipe.process(rx.read(0.05))
    return blocks


def at_rest(t: np.ndarray):
    n = len(t)
    return np.tile(Q0, (n, 1)), np.zeros((n, 2)), np.zeros((n, 2))


def close(sim, rx) -> None:
    rx.stop()
    if sim.link is not None:
        sim.link.close()
    else:
        sim._bus.shutdown()
        sim._bus = None


@pytest.mark.parametrize("link", LINKS)
def test_rest_signal_vibration_preload_and_rate(link: str) -> None:
    cfg = SimDaqConfig(modes=[], clock_ppm=0.0)
    sim, rx, pipe, clock = rig(at_rest, cfg, link=link)
    try:
        blocks = run_for(sim, rx, pipe, clock, 2.0)
    finally:
        close(sim, rx)
    forces = np.concatenate([b.cell_forces for b in blocks])
    assert abs(len(forces) - 20000) <= 100
    np.testing.assert_allclose(forces.mean(axis=0), cfg.preload_n, atol=0.05)
    std = forces.std(axis=0)
    assert np.all(std > 0.4 / 3 * 0.7) and np.all(std < 0.4 / 3 * 1.3)
    assert pipe.counter.stats.gaps == 0 and pipe.stats.saturated_samples == 0
    # every sample, in order: each block starts where the one before ended
    assert all(b.first_index == a.first_index + a.sample_count and not b.gap_before
               for a, b in itertools.pairwise(blocks))
    # 24-bit quantisation: counts are integers of the nominal 1e-5 N/count
    raw = np.concatenate([b.raw for b in blocks])
    assert raw.dtype == np.int32 and np.abs(raw).max() < 2**23


def test_saturation_is_flagged_above_the_range() -> None:
    def pushing(t: np.ndarray):
        q, qd, qdd = at_rest(t)
        qdd[:, 0] = np.where(t > 0.5, 100.0, 0.0)
        return q, qd, qdd

    sim, rx, pipe, clock = rig(pushing, SimDaqConfig(modes=[]), wrench_model(gain=1.0))
    try:
        blocks = run_for(sim, rx, pipe, clock, 1.0)
    finally:
        close(sim, rx)
    sat = np.concatenate([b.saturation for b in blocks])
    forces = np.concatenate([b.cell_forces for b in blocks])
    assert np.all(sat[:4000] == 0)
    # fx = 100 N shared by the x cells (50 N each > 44.5 N): bits 1 and 2
    assert np.all(sat[-4000:] == 0b110)
    assert np.all(np.abs(forces[-4000:, 1:]) == pytest.approx(44.5, abs=1e-4))
    assert pipe.stats.status_flags["adc_overrange"] > 0


@pytest.mark.parametrize("link", LINKS)
def test_injected_gap_malformed_frames_and_disconnect_are_visible(link: str) -> None:
    sim, rx, pipe, clock = rig(at_rest, SimDaqConfig(modes=[]), link=link)
    try:
        run_for(sim, rx, pipe, clock, 0.2)
        sim.inject_gap(37)
        sim.inject_malformed("short")
        sim.inject_malformed("bad_version")
        blocks = run_for(sim, rx, pipe, clock, 0.2)
        assert [b.gap_before for b in blocks if b.gap_before] == [37]
        assert pipe.stats.rejected == {"bad_length": 1, "bad_layout_version": 1}
        sim.disconnect()
        clock.t += 0.3
        sim.step()
        withheld = sim.samples_withheld
        assert withheld > 2000
        sim.reconnect()
        blocks = run_for(sim, rx, pipe, clock, 0.1)
        gaps = [b.gap_before for b in blocks if b.gap_before]
        assert gaps == [withheld]
    finally:
        close(sim, rx)


def test_structural_mode_rings_at_its_frequency_after_a_move() -> None:
    def kick(t: np.ndarray):
        q, qd, qdd = at_rest(t)
        qdd[:, 0] = np.where((t > 0.1) & (t < 0.102), 5000.0, 0.0)
        qd[:, 0] = np.where((t > 0.1) & (t < 0.102), 1e-3, 0.0)
        return q, qd, qdd

    cfg = SimDaqConfig(modes=[StructuralMode(108.0, 0.02, 1)], vibration_n=0.0, noise_n=0.0,
                       preload_n=(0.0, 0.0, 0.0), clock_ppm=0.0, gain_error=0.0)
    sim, rx, pipe, clock = rig(kick, cfg, wrench_model(gain=1e-3))
    try:
        blocks = run_for(sim, rx, pipe, clock, 0.6)
    finally:
        close(sim, rx)
    fx = np.concatenate([b.wrench[:, 0] for b in blocks]).astype(float)
    ring = fx[1100:5000]  # after the kick
    assert np.abs(ring).max() > 0.5
    spec = np.abs(np.fft.rfft(ring * np.hanning(len(ring))))
    freqs = np.fft.rfftfreq(len(ring), 1e-4)
    assert freqs[np.argmax(spec)] == pytest.approx(108.0, abs=3.0)
    # lightly damped: still ringing 0.1 s later, decayed by ~exp(-zeta w t)
    a1 = np.abs(fx[1200:1500]).max()
    a2 = np.abs(fx[2200:2500]).max()
    assert 0.1 < a2 / a1 < 0.5


def test_model_reactions_through_superb_kinematics() -> None:
    """The default reaction model: a balanced build at rest produces no reaction."""
    sim_cfg = SimDaqConfig(modes=[], vibration_n=0.0, noise_n=0.0, preload_n=(0.0, 0.0, 0.0))
    sim = SimulatedDaq(at_rest, sim_cfg)
    w = sim._wrench(*at_rest(np.zeros(5)))
    np.testing.assert_allclose(w, 0.0, atol=1e-9)
    q, qd, qdd = at_rest(np.zeros(5))
    qdd[:, 1] = 50.0
    sim_u = SimulatedDaq(at_rest, SimDaqConfig(modes=[], build="unbalanced"))
    assert np.abs(sim_u._wrench(q, qd, qdd)).max() > np.abs(sim._wrench(q, qd, qdd)).max()


def test_plant_motion_waits_for_the_plant_to_step() -> None:
    """The DAQ never samples past what the plant has simulated (a late, catching-up SYNC
    producer), unless the plant has stopped stepping for max_wait_s."""
    from superb_drivers.sim.motion import PlantMotion
    from superb_drivers.sim.plant import make_plant

    plant = make_plant()
    waiting = PlantMotion(plant, delay_s=0.0, max_wait_s=10.0)
    running_on = PlantMotion(plant, delay_s=0.0, max_wait_s=0.01)
    host = time.monotonic()
    plant.step(lambda t: (0.0, 0.0), 0.002, host_time=host)
    deadline = host + 0.05
    while time.monotonic() < deadline:  # let host time run past the plant
        time.sleep(0.005)
    assert waiting.now() == pytest.approx(host + 0.002, abs=1e-9)
    assert running_on.now() > host + 0.04
    waiting.close()
    running_on.close()
