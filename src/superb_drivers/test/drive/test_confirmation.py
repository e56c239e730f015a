"""Who may confirm a lock (drive.confirmation): on a bus that is not simulated, a named person."""

from __future__ import annotations

from superb_drivers.drive.bus import SIMULATED_INTERFACES, is_simulated_bus
from superb_drivers.drive.confirmation import SIMULATION_CONFIRMER, lock_refusal


def test_the_simulated_buses_are_the_links_to_the_simulated_drives() -> None:
    assert set(SIMULATED_INTERFACES) == {"virtual", "unix", "unix-p2p"}
    for interface in ("socketcan", "pcan", "kvaser", "socketcand", "udp_multicast"):
        assert not is_simulated_bus(interface)


def test_a_real_bus_needs_a_named_person() -> None:
    assert lock_refusal(False, False, "") is None  # a request, not a confirmation
    assert "must say who gave it" in str(lock_refusal(False, True, ""))
    assert "must say who gave it" in str(lock_refusal(False, True, "   "))
    assert "only the operator confirms" in str(lock_refusal(False, True, SIMULATION_CONFIRMER))
    assert lock_refusal(False, True, "ada@rig") is None


def test_a_simulated_bus_accepts_any_confirmation() -> None:
    for who in ("", SIMULATION_CONFIRMER, "ada@rig"):
        assert lock_refusal(True, True, who) is None
