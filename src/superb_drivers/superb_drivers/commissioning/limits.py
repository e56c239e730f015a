"""The limits drive_node configures on each drive, derived from its parameters (SI units), which
the commissioning check compares with what the drives hold."""

from __future__ import annotations

from dataclasses import dataclass

from superb_drivers.commissioning.settings import DriveSettings
from superb_drivers.drive.limits import AxisLimits, model_axis_limits

__all__ = ["ConfiguredLimits", "configured_limits"]


@dataclass(frozen=True)
class ConfiguredLimits:
    """What drive_node writes to one drive (SI)."""

    position_min: float
    position_max: float
    max_torque: float  # Nm, 0x6072
    velocity: float  # rad/s, the master's velocity limit


def configured_limits(settings: DriveSettings) -> dict[str, ConfiguredLimits]:
    """The limits drive_node derives from its parameters (the model's actuator ranges minus
    ``range_margin``, velocity and torque limits; drive_node.py and MasterConfig)."""
    from superb_kinematics.params import load_params

    axes: tuple[AxisLimits, ...] = model_axis_limits(
        load_params(settings.params_set), velocity=settings.velocity_limit or None,
        acceleration=settings.acceleration_limit, torque=settings.torque_limit or None,
        margin=settings.range_margin)
    max_torque = settings.torque_limit or min(a.torque for a in axes)
    return {name: ConfiguredLimits(a.position_min, a.position_max, max_torque, a.velocity)
            for name, a in zip(settings.joint_names, axes, strict=False)}
