"""CiA 402 (drives and motion control) device profile: pure functions, no I/O, no ROS.

Used by both sides of the bus so that they agree bit for bit:
- the master (``superb_drivers.drive``) decodes the statusword (0x6041) into a :class:`State` and
  picks the controlword (0x6040) that moves the drive one step towards a goal state;
- the simulated drive (``superb_drivers.sim.drive``) runs the device-side state machine
  (:func:`device_transition`) and encodes its statusword (:func:`statusword_for`).

Object indices, mode numbers and EMCY codes of the profile are collected here too.
"""

from __future__ import annotations

from enum import StrEnum

# --- object indices (CiA 301 communication profile + CiA 402 device profile) ----------------------
DEVICE_TYPE = 0x1000
ERROR_REGISTER = 0x1001
COB_ID_SYNC = 0x1005
COMM_CYCLE_PERIOD = 0x1006
COB_ID_EMCY = 0x1014
CONSUMER_HEARTBEAT = 0x1016
PRODUCER_HEARTBEAT = 0x1017
IDENTITY = 0x1018
RPDO_COMM = 0x1400
RPDO_MAP = 0x1600
TPDO_COMM = 0x1800
TPDO_MAP = 0x1A00
SERVO_KP = 0x2000
SERVO_KD = 0x2001
SERVO_KI = 0x2002
ABORT_CONNECTION_OPTION = 0x6007
ERROR_CODE = 0x603F
CONTROLWORD = 0x6040
STATUSWORD = 0x6041
QUICK_STOP_OPTION = 0x605A
FAULT_REACTION_OPTION = 0x605E
MODES_OF_OPERATION = 0x6060
MODES_DISPLAY = 0x6061
POSITION_DEMAND = 0x6062
POSITION_ACTUAL = 0x6064
FOLLOWING_ERROR_WINDOW = 0x6065
FOLLOWING_ERROR_TIMEOUT = 0x6066
VELOCITY_ACTUAL = 0x606C
MAX_TORQUE = 0x6072
RATED_TORQUE = 0x6076
TORQUE_ACTUAL = 0x6077
TARGET_POSITION = 0x607A
SOFTWARE_POSITION_LIMIT = 0x607D
QUICK_STOP_DECELERATION = 0x6085
ENCODER_RESOLUTION = 0x608F
TORQUE_OFFSET = 0x60B2
INTERPOLATION_PERIOD = 0x60C2
FOLLOWING_ERROR_ACTUAL = 0x60F4
SUPPORTED_MODES = 0x6502

# --- option codes (0x605A, 0x605E) --------------------------------------------------------------
QUICK_STOP_OPTION_HOLD = 6  # 0x605A: quick-stop ramp (0x6085), then stay in QUICK STOP ACTIVE
FAULT_REACTION_QUICK_STOP_RAMP = 2  # 0x605E: slow down on the quick-stop ramp, then FAULT

# --- modes of operation (0x6060) ------------------------------------------------------------------
MODE_NONE = 0
MODE_PROFILE_POSITION = 1
MODE_CSP = 8  # cyclic synchronous position
MODE_CSV = 9
MODE_CST = 10

# --- EMCY error codes (CiA 301 / CiA 402) -------------------------------------------------------
EMCY_NO_ERROR = 0x0000
EMCY_GENERIC = 0x1000
EMCY_HEARTBEAT = 0x8130  # life guard / heartbeat consumer timeout
EMCY_RPDO_TIMEOUT = 0x8250  # RPDO deadline (event timer) expired: setpoints stopped
EMCY_FOLLOWING_ERROR = 0x8611
EMCY_POSITION_LIMIT = 0xFF01  # manufacturer specific: target beyond the software position limit
EMCY_TORQUE_LIMIT = 0xFF02  # manufacturer specific: torque limit active

EMCY_NAMES = {
    EMCY_NO_ERROR: "no error",
    EMCY_GENERIC: "generic error",
    EMCY_HEARTBEAT: "heartbeat consumer timeout",
    EMCY_RPDO_TIMEOUT: "RPDO deadline (setpoints stopped)",
    EMCY_FOLLOWING_ERROR: "following error",
    EMCY_POSITION_LIMIT: "target beyond software position limit",
    EMCY_TORQUE_LIMIT: "torque limit",
}

# --- statusword bits ------------------------------------------------------------------------------
SW_READY_TO_SWITCH_ON = 1 << 0
SW_SWITCHED_ON = 1 << 1
SW_OPERATION_ENABLED = 1 << 2
SW_FAULT = 1 << 3
SW_VOLTAGE_ENABLED = 1 << 4
SW_QUICK_STOP = 1 << 5  # active low: 0 = quick stop active
SW_SWITCH_ON_DISABLED = 1 << 6
SW_WARNING = 1 << 7
SW_REMOTE = 1 << 9
SW_TARGET_REACHED = 1 << 10
SW_INTERNAL_LIMIT = 1 << 11
SW_DRIVE_FOLLOWS = 1 << 12  # CSP: drive follows the command value
SW_FOLLOWING_ERROR = 1 << 13

# --- controlword bits -----------------------------------------------------------------------------
CW_SWITCH_ON = 1 << 0
CW_ENABLE_VOLTAGE = 1 << 1
CW_QUICK_STOP = 1 << 2  # active low
CW_ENABLE_OPERATION = 1 << 3
CW_FAULT_RESET = 1 << 7

# Controlword commands (CiA 402 table "device control commands").
CMD_SHUTDOWN = 0x0006
CMD_SWITCH_ON = 0x0007
CMD_ENABLE_OPERATION = 0x000F
CMD_DISABLE_VOLTAGE = 0x0000
CMD_QUICK_STOP = 0x0002
CMD_DISABLE_OPERATION = 0x0007
CMD_FAULT_RESET = 0x0080


class State(StrEnum):
    """The CiA 402 power-drive-system states (value = name, as published on ``drive/state``)."""

    NOT_READY_TO_SWITCH_ON = "NOT_READY_TO_SWITCH_ON"
    SWITCH_ON_DISABLED = "SWITCH_ON_DISABLED"
    READY_TO_SWITCH_ON = "READY_TO_SWITCH_ON"
    SWITCHED_ON = "SWITCHED_ON"
    OPERATION_ENABLED = "OPERATION_ENABLED"
    QUICK_STOP_ACTIVE = "QUICK_STOP_ACTIVE"
    FAULT_REACTION_ACTIVE = "FAULT_REACTION_ACTIVE"
    FAULT = "FAULT"
    UNKNOWN = "UNKNOWN"


# (mask, value) of the statusword for each state, CiA 402 table "state coding".
_STATE_CODING: tuple[tuple[State, int, int], ...] = (
    (State.NOT_READY_TO_SWITCH_ON, 0x4F, 0x00),
    (State.SWITCH_ON_DISABLED, 0x4F, 0x40),
    (State.READY_TO_SWITCH_ON, 0x6F, 0x21),
    (State.SWITCHED_ON, 0x6F, 0x23),
    (State.OPERATION_ENABLED, 0x6F, 0x27),
    (State.QUICK_STOP_ACTIVE, 0x6F, 0x07),
    (State.FAULT_REACTION_ACTIVE, 0x4F, 0x0F),
    (State.FAULT, 0x4F, 0x08),
)
_STATE_BITS = {state: value for state, _mask, value in _STATE_CODING}


def decode_statusword(statusword: int) -> State:
    """The CiA 402 state encoded in a statusword (``UNKNOWN`` for an invalid bit pattern)."""
    for state, mask, value in _STATE_CODING:
        if statusword & mask == value:
            return state
    return State.UNKNOWN


def statusword_for(state: State, *, voltage: bool = True, remote: bool = True,
                   target_reached: bool = False, internal_limit: bool = False,
                   following_error: bool = False, drive_follows: bool = False,
                   warning: bool = False) -> int:
    """Encode ``state`` plus the informative bits into a statusword (device side)."""
    if state == State.UNKNOWN:
        raise ValueError("cannot encode the UNKNOWN state")
    word = _STATE_BITS[state]
    # Bit 5 (quick stop, active low) is part of the 0x6F codings; in the 0x4F-coded states it is
    # free: report "no quick stop".
    if state in (State.NOT_READY_TO_SWITCH_ON, State.SWITCH_ON_DISABLED,
                 State.FAULT_REACTION_ACTIVE, State.FAULT):
        word |= SW_QUICK_STOP
    for flag, bit in ((voltage, SW_VOLTAGE_ENABLED), (remote, SW_REMOTE),
                      (target_reached, SW_TARGET_REACHED), (internal_limit, SW_INTERNAL_LIMIT),
                      (following_error, SW_FOLLOWING_ERROR), (drive_follows, SW_DRIVE_FOLLOWS),
                      (warning, SW_WARNING)):
        if flag:
            word |= bit
    return word


def is_enabled(state: State) -> bool:
    """Power stage on and following setpoints."""
    return state == State.OPERATION_ENABLED


def is_fault(state: State) -> bool:
    return state in (State.FAULT, State.FAULT_REACTION_ACTIVE)


def device_transition(state: State, controlword: int, previous_controlword: int = 0,
                      quick_stop_option: int = 2) -> State:
    """Device-side state machine: the state after the drive receives ``controlword``.

    Only controlword-triggered transitions are handled here (CiA 402 transitions 2-12, 15, 16);
    the automatic ones (0/1 after boot, 13/14 on a fault, the end of a quick stop ramp) are driven
    by the device itself. Fault reset acts on the rising edge of bit 7.
    """
    cw = controlword
    if state == State.FAULT:
        if cw & CW_FAULT_RESET and not previous_controlword & CW_FAULT_RESET:
            return State.SWITCH_ON_DISABLED  # 15
        return state
    if state in (State.FAULT_REACTION_ACTIVE, State.NOT_READY_TO_SWITCH_ON, State.UNKNOWN):
        return state
    voltage = bool(cw & CW_ENABLE_VOLTAGE)
    quick_stop = not cw & CW_QUICK_STOP  # active low
    low = cw & 0x0F
    if not voltage:  # disable voltage: 7, 9, 10, 12
        return State.SWITCH_ON_DISABLED
    if state == State.QUICK_STOP_ACTIVE:
        if low == CMD_ENABLE_OPERATION and quick_stop_option in (5, 6, 7, 8):
            return State.OPERATION_ENABLED  # 16
        return state  # the ramp end (12) is automatic
    if quick_stop:
        if state == State.OPERATION_ENABLED:
            return State.QUICK_STOP_ACTIVE  # 11
        return State.SWITCH_ON_DISABLED  # 7, 10
    if low & 0x07 == CMD_SHUTDOWN:  # shutdown: 2, 6, 8
        return State.READY_TO_SWITCH_ON
    if low == CMD_SWITCH_ON:
        if state in (State.READY_TO_SWITCH_ON, State.OPERATION_ENABLED):
            return State.SWITCHED_ON  # 3, 5
        return state
    if low == CMD_ENABLE_OPERATION:
        if state in (State.SWITCHED_ON, State.READY_TO_SWITCH_ON):
            return State.OPERATION_ENABLED  # 4 (and 3+4)
        return state
    return state


def controlword_towards(current: State, goal: State) -> int | None:
    """Master side: the controlword for the next step from ``current`` towards ``goal``.

    ``goal`` is one of SWITCH_ON_DISABLED, READY_TO_SWITCH_ON, SWITCHED_ON, OPERATION_ENABLED,
    QUICK_STOP_ACTIVE. Returns None when ``current`` is the goal or when the goal cannot be reached
    by a command from ``current`` (FAULT_REACTION_ACTIVE, NOT_READY_TO_SWITCH_ON: wait).
    """
    if current == goal:
        return None
    if current == State.FAULT:
        return CMD_FAULT_RESET
    if current in (State.FAULT_REACTION_ACTIVE, State.NOT_READY_TO_SWITCH_ON, State.UNKNOWN):
        return None
    if goal == State.SWITCH_ON_DISABLED:
        return CMD_DISABLE_VOLTAGE
    if goal == State.QUICK_STOP_ACTIVE:
        return CMD_QUICK_STOP if current == State.OPERATION_ENABLED else None
    if current == State.QUICK_STOP_ACTIVE:
        return CMD_DISABLE_VOLTAGE  # leave quick stop through SWITCH_ON_DISABLED
    order = (State.SWITCH_ON_DISABLED, State.READY_TO_SWITCH_ON, State.SWITCHED_ON,
             State.OPERATION_ENABLED)
    if goal not in order:
        raise ValueError(f"not a goal state: {goal}")
    ci, gi = order.index(current), order.index(goal)
    if gi > ci:
        return (CMD_SHUTDOWN, CMD_SWITCH_ON, CMD_ENABLE_OPERATION)[ci]
    # going down: disable operation (OE -> SO), shutdown (-> RTSO)
    if goal == State.SWITCHED_ON:
        return CMD_DISABLE_OPERATION
    return CMD_SHUTDOWN


def emcy_name(code: int) -> str:
    """A readable name for an EMCY error code."""
    if code in EMCY_NAMES:
        return EMCY_NAMES[code]
    return f"error 0x{code:04X}"
