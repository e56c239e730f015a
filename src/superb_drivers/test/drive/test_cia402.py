"""CiA 402 state machine and word coding (pure functions)."""

import pytest
from superb_drivers.drive import cia402 as c
from superb_drivers.drive.cia402 import State

ALL = [s for s in State if s != State.UNKNOWN]


@pytest.mark.parametrize("state", ALL)
def test_statusword_roundtrip(state):
    assert c.decode_statusword(c.statusword_for(state)) == state
    # informative bits do not change the decoded state
    word = c.statusword_for(state, target_reached=True, following_error=True, warning=True)
    assert c.decode_statusword(word) == state


def test_decode_known_words_and_invalid():
    assert c.decode_statusword(0x0237) == State.OPERATION_ENABLED
    assert c.decode_statusword(0x0250) == State.SWITCH_ON_DISABLED
    assert c.decode_statusword(0x0221) == State.READY_TO_SWITCH_ON
    assert c.decode_statusword(0x0217) == State.QUICK_STOP_ACTIVE
    assert c.decode_statusword(0x0218) == State.FAULT
    assert c.decode_statusword(0x0001) == State.UNKNOWN  # bit 0 without 5: no valid coding


def test_enable_sequence_reaches_operation_enabled():
    state, prev = State.SWITCH_ON_DISABLED, 0
    seen = []
    while state != State.OPERATION_ENABLED:
        cw = c.controlword_towards(state, State.OPERATION_ENABLED)
        assert cw is not None
        state, prev = c.device_transition(state, cw, prev), cw
        seen.append(state)
        assert len(seen) < 5
    assert seen == [State.READY_TO_SWITCH_ON, State.SWITCHED_ON, State.OPERATION_ENABLED]


def test_quick_stop_and_disable_voltage():
    assert c.device_transition(State.OPERATION_ENABLED, c.CMD_QUICK_STOP) == \
        State.QUICK_STOP_ACTIVE
    assert c.device_transition(State.SWITCHED_ON, c.CMD_QUICK_STOP) == State.SWITCH_ON_DISABLED
    assert c.device_transition(State.OPERATION_ENABLED, c.CMD_DISABLE_VOLTAGE) == \
        State.SWITCH_ON_DISABLED
    # option 2: leaving QUICK_STOP_ACTIVE is automatic, enable operation does not resume
    assert c.device_transition(State.QUICK_STOP_ACTIVE, c.CMD_ENABLE_OPERATION, 0, 2) == \
        State.QUICK_STOP_ACTIVE
    assert c.device_transition(State.QUICK_STOP_ACTIVE, c.CMD_ENABLE_OPERATION, 0, 6) == \
        State.OPERATION_ENABLED
    assert c.device_transition(State.OPERATION_ENABLED, c.CMD_DISABLE_OPERATION) == \
        State.SWITCHED_ON


def test_fault_reset_needs_a_rising_edge():
    assert c.device_transition(State.FAULT, c.CMD_FAULT_RESET, 0) == State.SWITCH_ON_DISABLED
    assert c.device_transition(State.FAULT, c.CMD_FAULT_RESET, c.CMD_FAULT_RESET) == State.FAULT
    assert c.device_transition(State.FAULT, c.CMD_ENABLE_OPERATION, 0) == State.FAULT
    assert c.controlword_towards(State.FAULT, State.OPERATION_ENABLED) == c.CMD_FAULT_RESET
    assert c.controlword_towards(State.FAULT_REACTION_ACTIVE, State.SWITCH_ON_DISABLED) is None


def test_controlword_towards_lower_states():
    assert c.controlword_towards(State.OPERATION_ENABLED, State.SWITCH_ON_DISABLED) == \
        c.CMD_DISABLE_VOLTAGE
    assert c.controlword_towards(State.OPERATION_ENABLED, State.SWITCHED_ON) == \
        c.CMD_DISABLE_OPERATION
    assert c.controlword_towards(State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE) == \
        c.CMD_QUICK_STOP
    assert c.controlword_towards(State.OPERATION_ENABLED, State.OPERATION_ENABLED) is None
    with pytest.raises(ValueError):
        c.controlword_towards(State.SWITCHED_ON, State.FAULT)
    with pytest.raises(ValueError):
        c.statusword_for(State.UNKNOWN)
