"""Who may confirm a mechanical lock (no ROS, no bus): the rule drive_node applies to every
``drive/set_lock`` request (docs/experiments.md, "The operator's locks").

On a simulated bus (:func:`superb_drivers.drive.bus.is_simulated_bus`) a lock may be confirmed
automatically, by :data:`SIMULATION_CONFIRMER`. On any other bus only a person confirms one: a
confirmation must name who gave it, and an automatic one is refused.
"""

from __future__ import annotations

#: who confirms a lock when nobody does: drive_node's or the sequencer's auto-confirmation
#: (simulated buses only; refused as a confirmation on a real bus)
SIMULATION_CONFIRMER = "simulation"


def lock_refusal(simulated_bus: bool, confirmed: bool, confirmed_by: str) -> str | None:
    """Why drive/set_lock refuses a request (None: accepted). On a bus that is not simulated a
    confirmation must name the person who gave it, and an automatic one ("simulation") is no
    confirmation there."""
    if not confirmed or simulated_bus:
        return None
    who = confirmed_by.strip()
    if not who:
        return ("refused: a lock confirmation on a real bus must say who gave it "
                "(confirmed_by: the operator at the prompt)")
    if who == SIMULATION_CONFIRMER:
        return (f"refused: confirmed_by {SIMULATION_CONFIRMER!r} on a real bus: only the "
                "operator confirms a mechanical lock here")
    return None
