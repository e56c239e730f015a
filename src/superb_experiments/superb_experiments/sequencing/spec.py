"""One experiment run as the sequencer executes it (ROS-free twin of superb_msgs/ExperimentSpec).

Angles in rad, times in s. ``kind`` is "profile" (a single-actuator move from ``start_theta`` to
``goal_theta`` aimed at ``peak_tip_accel_g`` or shaped by the limits) or "sweep" (a chirp of one
actuator about ``start_theta``, the centre pose). :func:`validate` names the first bad field.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, field
from typing import Any

JOINTS = ("actuator_1", "actuator_2")
BUILDS = ("balanced", "unbalanced")
KINDS = ("profile", "sweep")
NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.\-]*")

#: Thesis poses (chapter 4, section IV), deg: psi_1 moves start at (30, 135), psi_2 moves at
#: (45, 150); both move "through the middle of the workspace" (45, 135), here symmetrically to
#: (60, 135) and (45, 120). Sweeps run about the centre (45, 135).
THESIS_START_DEG = {1: (30.0, 135.0), 2: (45.0, 150.0)}
THESIS_GOAL_DEG = {1: (60.0, 135.0), 2: (45.0, 120.0)}
CENTRE_DEG = (45.0, 135.0)


class SpecError(ValueError):
    """An experiment spec holds an invalid value (the message names the field)."""


@dataclass
class Experiment:
    """Everything the sequencer needs for one run (SI units, rad)."""

    campaign: str
    run_id: str
    dof: int
    build: str = "balanced"
    kind: str = "profile"
    start_theta: tuple[float, float] = (0.0, 0.0)
    goal_theta: tuple[float, float] | None = None
    peak_tip_accel_g: float | None = None
    max_velocity: float | None = None      # rad/s on the moving actuator (None: model default)
    max_acceleration: float | None = None  # rad/s^2
    max_jerk: float | None = None          # rad/s^3
    sample_rate: float = 1000.0            # Hz of the planned trajectory
    chirp_f0: float = 0.0
    chirp_f1: float = 0.0
    chirp_duration: float = 0.0
    chirp_amplitude: float = 0.0           # rad on the moving actuator
    repetitions: int = 1
    settle_time: float = 0.5
    tare_duration: float = 0.0             # 0 = the load-cell node's default
    notes: str = ""
    plan_entry: dict[str, Any] = field(default_factory=dict)

    @property
    def moving_joint(self) -> str:
        return JOINTS[self.dof - 1]

    @property
    def idle_joint(self) -> str:
        return JOINTS[2 - self.dof]

    def run_ids(self) -> list[str]:
        """One bag per repetition: ``run_id`` alone, or ``run_id-r01`` ... when repeated."""
        if self.repetitions == 1:
            return [self.run_id]
        return [f"{self.run_id}-r{k:02d}" for k in range(1, self.repetitions + 1)]

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["start_theta"] = [float(x) for x in self.start_theta]
        d["goal_theta"] = None if self.goal_theta is None else [float(x) for x in self.goal_theta]
        return d


def _positive(name: str, value: float | None, allow_none: bool = True) -> None:
    if value is None:
        if not allow_none:
            raise SpecError(f"{name}: required")
        return
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise SpecError(f"{name}: must be a finite number > 0, got {value!r}")


def _pair(name: str, value: Any) -> None:
    if (not isinstance(value, (list, tuple)) or len(value) != 2
            or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in value)):
        raise SpecError(f"{name}: expected two finite angles (rad), got {value!r}")


def validate(exp: Experiment) -> Experiment:
    """Check the fields that do not need the model (the planner checks the limits)."""
    for what in ("campaign", "run_id"):
        value = getattr(exp, what)
        if not isinstance(value, str) or not NAME_RE.fullmatch(value):
            raise SpecError(f"{what}: {value!r} is not a valid name (letters, digits, _ . -)")
    if exp.dof not in (1, 2):
        raise SpecError(f"dof: must be 1 or 2, got {exp.dof!r}")
    if exp.build not in BUILDS:
        raise SpecError(f"build: must be one of {BUILDS}, got {exp.build!r}")
    if exp.kind not in KINDS:
        raise SpecError(f"kind: must be one of {KINDS}, got {exp.kind!r}")
    _pair("start_theta", exp.start_theta)
    if not isinstance(exp.repetitions, int) or isinstance(exp.repetitions, bool) \
            or not 1 <= exp.repetitions <= 1000:
        raise SpecError(f"repetitions: must be an integer in 1..1000, got {exp.repetitions!r}")
    for name in ("settle_time", "tare_duration"):
        v = getattr(exp, name)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= 600):
            raise SpecError(f"{name}: must be in [0, 600] s, got {v!r}")
    _positive("sample_rate", exp.sample_rate, allow_none=False)
    if exp.kind == "profile":
        if exp.goal_theta is None:
            raise SpecError("goal_theta: required for a profile run")
        _pair("goal_theta", exp.goal_theta)
        for name in ("peak_tip_accel_g", "max_velocity", "max_acceleration", "max_jerk"):
            _positive(name, getattr(exp, name))
        limits = (exp.max_velocity, exp.max_acceleration, exp.max_jerk)
        if exp.peak_tip_accel_g is None and all(v is None for v in limits):
            raise SpecError("peak_tip_accel_g: give it, or limits (max_velocity, "
                            "max_acceleration, max_jerk)")
    else:
        for name in ("chirp_f0", "chirp_f1", "chirp_duration", "chirp_amplitude"):
            _positive(name, getattr(exp, name), allow_none=False)
    return exp
