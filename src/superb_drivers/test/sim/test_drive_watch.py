"""A simulated drive's watch over its master: a loss counts on the second late check, once."""

from __future__ import annotations

from superb_drivers.sim.drive_config import read_config
from superb_drivers.sim.drive_watch import CommWatch

CONSUMER = (127 << 16) | 100  # producer 127, 100 ms


def test_heartbeat_loss_needs_two_late_checks_and_is_reported_once() -> None:
    w = CommWatch()
    assert not w.heartbeat_lost(10.0, CONSUMER)  # no heartbeat yet: not watched
    w.on_heartbeat(10.0)
    assert not w.heartbeat_lost(10.05, CONSUMER)
    assert not w.heartbeat_lost(10.2, CONSUMER)  # late once: a frame may still be queued
    assert w.heartbeat_lost(10.25, CONSUMER) and w.hb_lost
    assert not w.heartbeat_lost(10.3, CONSUMER)  # reported once
    w.on_heartbeat(10.4)
    assert not w.hb_lost and not w.heartbeat_lost(10.45, CONSUMER)
    assert not w.heartbeat_lost(99.0, 127 << 16)  # time 0: not watched
    w.reset_heartbeat()
    assert w.hb_last is None and not w.heartbeat_lost(200.0, CONSUMER)


def test_a_late_check_followed_by_an_rpdo_is_no_loss() -> None:
    w = CommWatch()
    assert not w.rpdo_lost(1.0, 0.9, 0.05)        # late once
    assert not w.rpdo_lost(1.01, 1.005, 0.05)     # an RPDO came meanwhile
    assert not w.rpdo_lost(1.2, 1.005, 0.05)      # late once again
    assert w.rpdo_lost(1.25, 1.005, 0.05)         # twice in a row: missed
    assert not w.rpdo_lost(1.3, 1.005, 0.05)      # then watched afresh
    assert not w.rpdo_lost(5.0, None, 0.05) and not w.rpdo_lost(5.0, 1.0, 0.0)


def test_the_configuration_is_read_in_si_units() -> None:
    objects = {(0x6076, 0): 40_000, (0x1016, 1): CONSUMER, (0x6072, 0): 5000,
               (0x6065, 0): 1000, (0x6066, 0): 20, (0x607D, 1): -2000, (0x607D, 2): 2000,
               (0x1006, 0): 1000}

    def get(index: int, subindex: int = 0) -> int | float:
        return objects.get((index, subindex), 0)

    cfg = read_config(get)
    assert cfg["rated"] == 40.0 and cfg["tau_max"] == 131.0  # 5x rated, capped at the peak
    assert cfg["fe_timeout"] == 0.02 and cfg["cycle"] == 1e-3
    assert cfg["pmin"] == -cfg["pmax"] < 0 and cfg["hb_consumer"] == CONSUMER
