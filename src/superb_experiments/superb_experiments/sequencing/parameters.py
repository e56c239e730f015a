"""The sequencer's parameters and how they make its ``SequencerConfig`` and slow-move limits."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from superb_common import Param
from superb_experiments.sequencing.planner import SlowMoveLimits
from superb_experiments.sequencing.rig import SequencerConfig

__all__ = ["CONFIG_PARAMETERS", "parameter_table", "sequencer_config", "slow_move_limits"]


def parameter_table(bags_root: Path) -> dict[str, Param]:
    """The sequencer's parameters: the model is read-only (the planner is built from it at
    start-up); every other one is applied from the next experiment on (a running one keeps the
    configuration it started with)."""
    d, s = SequencerConfig(), SlowMoveLimits()
    return {
        "auto_confirm_locks": Param(False, "confirm mechanical locks automatically, simulated "
                                    "drive bus only (drive/state simulated_bus: a change to "
                                    "true is refused otherwise, and so is a run); false = wait "
                                    "for the operator's drive/set_lock confirmed=true"),
        "model_params": Param("superb", "superb_kinematics parameter set (superb | ds4 | YAML "
                              "path)", read_only=True),
        "bags_root": Param(str(bags_root), "folder the recorder writes to (for the free-space "
                           "check)"),
        "lock_timeout": Param(d.lock_timeout, "s for an automatic lock to show", (0.1, 600.0)),
        "operator_timeout": Param(d.operator_timeout, "s to wait for the operator to confirm "
                                  "a lock", (1.0, 86400.0)),
        "enable_timeout": Param(d.enable_timeout, "s for ENABLE to show", (0.1, 600.0)),
        "drive_timeout": Param(d.drive_timeout, "s without drive/state = drive_node lost "
                               "(abort)", (0.05, 60.0)),
        "loadcell_timeout": Param(d.loadcell_timeout, "s without loadcell/blocks = DAQ "
                                  "disconnected (abort)", (0.05, 60.0)),
        "preflight_window": Param(d.preflight_window, "s of gap-free load-cell blocks required "
                                  "in preflight", (0.0, 60.0)),
        "min_free_mb": Param(d.min_free_mb, "MB free for bags required in preflight",
                             (0.0, 1e12)),
        "pre_roll": Param(d.pre_roll, "s recorded at rest before the motion", (0.0, 60.0)),
        "flush_time": Param(d.flush_time, "s recorded beyond the settle time, for messages "
                            "still in flight to the recorder", (0.0, 60.0)),
        "enable_attempts": Param(d.enable_attempts, "ENABLE tries before a run is aborted "
                                 "(transient SDO errors)", (1, 10)),
        "position_tolerance": Param(d.position_tolerance, "rad allowed between the rig and "
                                    "the start pose", (1e-5, 1.0)),
        "motion_margin": Param(d.motion_margin, "s allowed beyond a motion's planned duration",
                               (0.1, 600.0)),
        "move_max_velocity": Param(s.max_velocity, "rad/s of the positioning moves",
                                   (0.01, 10.0)),
        "move_max_acceleration": Param(s.max_acceleration, "rad/s^2 of the positioning moves",
                                       (0.01, 100.0)),
        "move_max_jerk": Param(s.max_jerk, "rad/s^3 of the positioning moves", (0.1, 10000.0)),
    }


#: SequencerConfig fields set from the parameter of the same name
CONFIG_PARAMETERS = ("auto_confirm_locks", "lock_timeout", "operator_timeout", "enable_timeout",
                     "drive_timeout", "loadcell_timeout", "preflight_window", "min_free_mb",
                     "pre_roll", "flush_time", "enable_attempts", "position_tolerance",
                     "motion_margin")


def sequencer_config(values: Mapping[str, Any]) -> SequencerConfig:
    """The run configuration of the parameter ``values`` (the defaults for the others)."""
    return replace(SequencerConfig(), **{name: values[name] for name in CONFIG_PARAMETERS})


def slow_move_limits(values: Mapping[str, Any]) -> SlowMoveLimits:
    """The limits of the positioning moves in the parameter ``values`` (rad/s, rad/s^2,
    rad/s^3)."""
    return SlowMoveLimits(max_velocity=values["move_max_velocity"],
                          max_acceleration=values["move_max_acceleration"],
                          max_jerk=values["move_max_jerk"])
