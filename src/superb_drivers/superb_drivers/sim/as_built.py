"""The as-built parameters of the simulated rig: overlays shipped here, loaded by the model's
``superb_kinematics.as_built``.

The simulated plant and the simulated load cells use them; everything that stands for the
software (planner, feedforward, kinematics_node, analysis) keeps the nominal set, as on the real
rig. Overlays shipped with this package: ``superb_drivers/as_built/*.yaml`` (``thesis``).
"""

from __future__ import annotations

from importlib import resources
from typing import Any

AS_BUILT_FOLDER = resources.files("superb_drivers") / "as_built"


def shipped() -> tuple[str, ...]:
    """Names of the shipped overlays."""
    from superb_kinematics.as_built import shipped_overlays

    return tuple(shipped_overlays([AS_BUILT_FOLDER]))


def load_rig_params(params_set: str, as_built: str | list[str] | None) -> Any:
    """``superb_kinematics.as_built.AsBuilt`` of ``params_set`` with the ``as_built`` overlays
    (shipped names or paths, a list or a comma-separated string; ""/"none": nominal)."""
    from superb_kinematics.as_built import load_as_built

    return load_as_built(as_built, base=params_set, folders=[AS_BUILT_FOLDER])
