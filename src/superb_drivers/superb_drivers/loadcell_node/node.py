"""loadcell_node: 10 kHz load-cell DAQ -> calibrated, time-stamped blocks, wrench and diagnostics.

Reads CAN FD frames from a DAQ backend (superb_drivers.loadcell.backend), runs the ROS-free
pipeline (superb_drivers.loadcell.pipeline) every `poll_period` and publishes
- `loadcell/blocks` (superb_msgs/LoadCellBlock, `block_size` samples, gap-flagged),
- `loadcell/wrench` (geometry_msgs/WrenchStamped, mean over `wrench_decimation` samples),
- `diagnostics` (rate, gaps, malformed frames, saturation, tare, DAQ link; ERROR when it is silent),
and serves `loadcell/tare` (superb_msgs/Tare). See docs/loadcells.md.
"""

from __future__ import annotations

import argparse
import array
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from typing import Any

import can
import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from superb_common import NodeParameters, NodeRunner, ParameterError
from superb_drivers.lifecycle.managed import ManagedDriver
from superb_drivers.loadcell.backend import CanFdDaq, DaqBackend, name_os_thread
from superb_drivers.loadcell.calibration import CalibrationError, load_calibration
from superb_drivers.loadcell.pipeline import Block, LoadCellPipeline
from superb_drivers.loadcell.stream import StreamDaq
from superb_drivers.loadcell_node.diagnostics import LinkView, daq_status
from superb_drivers.loadcell_node.parameters import (
    PARAMETERS,
    check_parameters,
    default_calibration_file,
)
from superb_drivers.loadcell_node.tare import TareService
from superb_msgs.msg import DriveState, LoadCellBlock
from superb_msgs.srv import Tare

# (the parameter table lives in .parameters; re-exported here)
__all__ = ["PARAMETERS", "LoadCellNode", "check_parameters", "default_calibration_file", "main"]

BLOCK_QOS = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.RELIABLE)


def _stamp(t: float) -> Time:
    sec = int(t // 1.0)
    return Time(sec=sec, nanosec=min(999_999_999, round((t - sec) * 1e9)))


class LoadCellNode(TareService, ManagedDriver):
    """The load-cell driver node, a lifecycle node; `daq` is any DaqBackend (default: CanFdDaq
    from parameters, made at each configuration).

    - configure: load the calibration, open the DAQ link and wait up to ``configure_timeout``
      for its first valid frame (fails with the reason: no calibration, no bus, a silent DAQ);
    - activate: the worker thread processes frames and publishes; deactivate: it stops;
    - cleanup / shutdown: the DAQ link closed.

    A `superb_drivers.sim.daq.SimulatedDaq` may be passed as well: the node then reads its frames
    through a CanFdDaq on the simulator's virtual channel (the production CAN FD path). The node
    starts and stops its backend reader, never the simulated device.
    """

    def __init__(self, daq: Any = None, defaults: Mapping[str, Any] | None = None,
                 **node_kwargs: Any) -> None:
        """``defaults``: parameter defaults of an embedding (sim_rig: the simulation's
        overrides), below a parameter file or ``-p`` for the node; ValueError for a name that
        is not a parameter."""
        unknown = sorted(set(defaults or {}) - set(PARAMETERS))
        if unknown:
            raise ValueError(f"loadcell_node has no parameters {unknown}")
        super().__init__("loadcell_node", **node_kwargs)
        self.params = NodeParameters(self)
        p = self.params.declare_all(PARAMETERS, defaults)
        p["calibration_file"] = p["calibration_file"] or default_calibration_file()
        try:
            self.params.on_change(self._apply_parameters, check_parameters)
        except ParameterError as exc:
            raise SystemExit(f"loadcell_node: {exc}") from exc
        self.calibration_file = str(p["calibration_file"])
        self.sample_rate = float(p["sample_rate"])
        self.block_size = int(p["block_size"])
        self.frame_id = str(p["frame_id"])
        self._lock = threading.Lock()  # pipeline state: worker thread vs. service callback
        self.pipeline: LoadCellPipeline | None = None  # one per configuration
        self._daq_arg = daq
        self.daq: DaqBackend | None = None
        self._apply_parameters(p, ())
        self._blocks_pub = self.create_publisher(LoadCellBlock, "loadcell/blocks", BLOCK_QOS)
        self._wrench_pub = self.create_publisher(WrenchStamped, "loadcell/wrench", 50)
        self._diag_pub = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.create_service(Tare, "loadcell/tare", self._on_tare)
        # the motion check reads drive/state (20 Hz), not joint_states (250 Hz): it needs no
        # more, and each message costs executor time (docs/loadcells.md)
        self.create_subscription(DriveState, "drive/state", self._on_drive_state, 10)
        self._last_motion: tuple[float, float] | None = None  # (monotonic, max |velocity|)
        self._reset_stream(frame_seen=False)
        self._last_tare_message = "not tared"
        self._stop = threading.Event()
        self._worker: threading.Thread | None = None

    # --- set-up ----------------------------------------------------------------------------------
    def _apply_parameters(self, values: Mapping[str, Any], _changed: Any) -> None:
        """The run-time parameters take effect: read by the worker at its next poll, by the
        next tare, by the next wrench message, by the next configuration."""
        self.wrench_decimation = int(values["wrench_decimation"])
        self.link_timeout = float(values["link_timeout"])
        self.tare_duration = float(values["tare_duration"])
        self.motion_velocity = float(values["motion_velocity_threshold"])
        self.motion_timeout = float(values["drive_state_timeout"])
        self.configure_timeout = float(values["configure_timeout"])
        self.retry_period = float(values["configure_retry_period"])
        self._poll_period = float(values["poll_period"])
        self._diag_period = 1.0 / float(values["diagnostics_rate"])
        self._tare_limits = (float(values["tare_max_std"]), float(values["tare_max_peak_to_peak"]))
        with self._lock:
            if self.pipeline is not None:
                self.pipeline.tare.max_std_n, self.pipeline.tare.max_ptp_n = self._tare_limits

    def _make_backend(self, daq: Any) -> DaqBackend:
        if daq is not None and hasattr(daq, "read"):
            return daq
        if daq is not None and hasattr(daq, "channel") and hasattr(daq, "inject_gap"):
            return CanFdDaq(interface=daq.interface, channel=daq.channel, fd=True,
                            arbitration_id=daq.config.arbitration_id)
        if daq is not None:
            raise TypeError(f"not a DAQ backend: {daq!r}")
        p = {name: self.get_parameter(name).value for name in PARAMETERS}
        if p["interface"] == "unix":  # a bridge of the simulated devices: read in blocks
            return StreamDaq(str(p["channel"]), arbitration_id=int(p["arbitration_id"]))
        kwargs: dict[str, Any] = {}
        if int(p["bitrate"]) > 0:
            kwargs["bitrate"] = int(p["bitrate"])
        if int(p["data_bitrate"]) > 0:
            kwargs["data_bitrate"] = int(p["data_bitrate"])
        return CanFdDaq(interface=str(p["interface"]), channel=str(p["channel"]),
                        fd=bool(p["fd"]), arbitration_id=int(p["arbitration_id"]),
                        bus_kwargs=kwargs)

    # --- lifecycle transitions (superb_drivers.lifecycle.managed) -----------------------------
    def configure_hardware(self) -> str | None:
        """Load the calibration, open the DAQ link, wait for its first valid frame."""
        try:
            calibration = load_calibration(self.calibration_file)
        except CalibrationError as exc:
            return f"calibration {self.calibration_file}: {exc}"
        daq = self._make_backend(self._daq_arg)
        self.daq = daq
        try:
            daq.start()
        except (can.CanError, OSError, ValueError) as exc:
            return f"DAQ link {daq.description} not available ({exc})"
        deadline = time.monotonic() + self.configure_timeout
        while True:  # (the frames read here are dropped: activation starts a fresh stream)
            batch = daq.read(min(0.05, max(0.0, deadline - time.monotonic())))
            if len(batch.frames):
                break
            if time.monotonic() >= deadline:
                return (f"no frame from the DAQ on {daq.description} in "
                        f"{self.configure_timeout:g} s (DAQ off or not connected?)")
        p = {name: self.get_parameter(name).value for name in PARAMETERS}
        pipeline = LoadCellPipeline(
            calibration, self.block_size, self.sample_rate,
            tare_history_s=float(p["tare_history"]), tare_max_std_n=self._tare_limits[0],
            tare_max_ptp_n=self._tare_limits[1])
        with self._lock:
            self.calibration = calibration
            self.pipeline = pipeline
            self._reset_stream(frame_seen=True)
        self.get_logger().info(
            f"reading {daq.description}: {self.sample_rate:.0f} Hz, blocks of "
            f"{self.block_size}, calibration {self.calibration_file}")
        return None

    def _reset_stream(self, frame_seen: bool) -> None:
        """Link and wrench state of a new configuration (under the lock); ``frame_seen``: the
        configuration saw a frame now."""
        self._wrench_acc: list[np.ndarray] = []
        self._wrench_acc_n = 0
        self._wrench_first: int | None = None
        self._last_frame: float | None = time.monotonic() if frame_seen else None
        self._link_up = False
        self._link_losses = 0
        self._diag_prev = (time.monotonic(), 0, 0, 0, 0)  # t, samples, gaps, sat, rejected

    def activate_hardware(self) -> str | None:
        """Stream: the worker thread processes frames and publishes."""
        if self.daq is None or self.pipeline is None:
            return "not configured"
        self._stop = threading.Event()
        self._worker = threading.Thread(target=self._run, args=(self._stop,),
                                        name="loadcell-worker", daemon=True)
        self._worker.start()
        return None

    def deactivate_hardware(self) -> None:
        """Stop publishing (frames received meanwhile are dropped at the next activation)."""
        self._stop.set()
        worker = self._worker
        if worker is not None and worker.is_alive() and worker is not threading.current_thread():
            worker.join(timeout=2.0)
        self._worker = None

    def release_hardware(self) -> None:
        self.deactivate_hardware()
        if self.daq is not None:
            self.daq.stop()
            self.daq = None
        with self._lock:
            self.pipeline = None

    # --- data path -------------------------------------------------------------------------------
    def _run(self, stop: threading.Event) -> None:
        """Worker thread: process frames every poll_period, diagnostics every 1/diagnostics_rate.

        A thread of its own, so the data path does not depend on the executor the node is
        composed into (timers of rclpy's EventsExecutor.spin() do not fire on this Jazzy build).
        """
        name_os_thread("lc-worker")
        next_diag = time.monotonic() + self._diag_period
        with self._lock:  # frames that arrived while inactive are not this activation's
            if self.daq is not None:
                self.daq.read(0.0)
        while not stop.wait(self._poll_period):
            try:
                with self._lock:
                    self._poll()
                    if time.monotonic() >= next_diag:
                        next_diag += self._diag_period
                        self._publish_diagnostics()
            except Exception as exc:  # never die silently: log and go on
                if stop.is_set() or not self.context.ok():
                    return  # shutting down
                self.get_logger().error(f"load-cell worker: {exc!r}")

    def _poll(self) -> None:
        pipeline, daq = self.pipeline, self.daq
        if pipeline is None or daq is None:
            return
        batch = daq.read(0.0)
        now = time.monotonic()
        if len(batch.frames):
            self._last_frame = now
            if not self._link_up:
                self._link_up = True
                self.get_logger().info("DAQ link up")
        blocks = pipeline.process(batch)
        if self._link_up and (self._last_frame is None or now - self._last_frame
                              > self.link_timeout):
            self._link_up = False
            self._link_losses += 1
            self.get_logger().error(
                f"DAQ stopped answering (no valid frame for {self.link_timeout:.2f} s)")
            blocks.extend(pipeline.flush())
        for b in blocks:
            self._publish_block(b)

    def _publish_block(self, b: Block) -> None:
        assert self.pipeline is not None  # (the worker runs while configured)
        msg = LoadCellBlock()
        msg.header.stamp = _stamp(b.stamp)
        msg.header.frame_id = self.frame_id
        msg.first_sample_index = b.first_index
        msg.sample_rate = 1.0 / self.pipeline.clock.period
        msg.sample_count = b.sample_count
        msg.gap_before = b.gap_before
        msg.tared = b.tared
        msg.raw_counts = array.array("i", b.raw.tobytes())
        msg.cell_forces = array.array("f", b.cell_forces.tobytes())
        w = np.ascontiguousarray(b.wrench.T)
        msg.fx = array.array("f", w[0].tobytes())
        msg.fy = array.array("f", w[1].tobytes())
        msg.mz = array.array("f", w[2].tobytes())
        msg.saturation = array.array("B", b.saturation.tobytes())
        self._blocks_pub.publish(msg)
        self._accumulate_wrench(b)

    def _accumulate_wrench(self, b: Block) -> None:
        if b.gap_before:
            self._wrench_acc, self._wrench_acc_n, self._wrench_first = [], 0, None
        if self._wrench_first is None:
            self._wrench_first = b.first_index
        self._wrench_acc.append(b.wrench)
        self._wrench_acc_n += b.sample_count
        d = self.wrench_decimation
        if self._wrench_acc_n < d:
            return
        allw = np.concatenate(self._wrench_acc) if len(self._wrench_acc) > 1 else b.wrench
        m = allw.shape[0] // d
        means = allw[: m * d].reshape(m, d, 3).mean(axis=1)
        assert self.pipeline is not None
        for j in range(m):
            centre = self._wrench_first + j * d + (d - 1) / 2.0
            clock = self.pipeline.clock
            t = clock.time_of(int(centre)) + (centre % 1.0) * clock.period
            ws = WrenchStamped()
            ws.header.stamp = _stamp(t)
            ws.header.frame_id = self.frame_id
            ws.wrench.force.x = float(means[j, 0])
            ws.wrench.force.y = float(means[j, 1])
            ws.wrench.torque.z = float(means[j, 2])
            self._wrench_pub.publish(ws)
        rest = allw[m * d :]
        self._wrench_acc = [rest] if rest.shape[0] else []
        self._wrench_acc_n = rest.shape[0]
        self._wrench_first += m * d

    # --- diagnostics -----------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        pipeline, daq = self.pipeline, self.daq
        if pipeline is None or daq is None:
            return
        link = LinkView(self._link_up, self._last_frame, self._link_losses, self._last_motion,
                        self._last_tare_message)
        status, self._diag_prev = daq_status(pipeline, daq, link, self._diag_prev)
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(arr)


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="loadcell_node",
        description="Load-cell DAQ driver, a lifecycle node: CAN FD frames -> "
                    "superb_msgs/LoadCellBlock (loadcell/blocks), loadcell/wrench, diagnostics, "
                    "loadcell/tare. By default it brings itself up: configure (calibration, DAQ "
                    "link, first frame; retried every configure_retry_period s while the DAQ is "
                    "absent), then activate. Settings are ROS parameters: --ros-args -p "
                    "interface:=socketcan -p channel:=can0 ... or --params-file "
                    "config/loadcell_node.yaml",
    )
    parser.add_argument("--managed", action="store_true",
                        help="stay unconfigured and wait for the lifecycle transitions "
                        "(change_state service; the bringup command sends them)")
    return parser.parse_args(argv)


def main(args: Sequence[str] | None = None) -> None:
    argv = list(sys.argv if args is None else args)
    ns = parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    with NodeRunner(argv) as runner:
        node = runner.add(LoadCellNode())
        runner.at_stop(node.stop)
        if not ns.managed:
            node.bring_up(node.retry_period)
        runner.spin()


if __name__ == "__main__":
    main()
