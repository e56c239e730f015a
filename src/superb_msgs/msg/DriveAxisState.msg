# State of one CiA 402 drive axis, decoded by drive_node.

string joint_name           # "actuator_1" or "actuator_2" (docs/graph.md)
uint8 node_id               # CANopen node id
uint16 statusword           # CiA 402 statusword (0x6041), raw
string state                # decoded CiA 402 state, e.g. OPERATION_ENABLED, FAULT, SWITCH_ON_DISABLED
int8 mode_of_operation      # 0x6061 display; 8 = cyclic synchronous position
bool enabled                # power stage enabled (OPERATION_ENABLED)
bool locked                 # idle axis locked mechanically (confirmed) and held disabled
bool lock_pending           # the operator was asked to fit or remove the lock, not yet confirmed (held disabled)
string lock_confirmed_by    # who confirmed this axis' last lock fit or removal (SetAxisLock confirmed_by; "simulation" when automatic), '' if none since drive_node started
bool fault                  # drive in FAULT or FAULT_REACTION_ACTIVE, or no longer trusted (fault_reason)
string fault_reason         # why the master counts the axis as faulted beyond its CiA 402 state, e.g. "drive rebooted: ..." ('' if none)
uint16 last_emcy_code       # last EMCY error code received (0 = none)
float64 position            # rad, actuator angle q_k
float64 velocity            # rad/s
float64 effort              # Nm, actual torque
float64 position_setpoint   # rad, last commanded position
float64 following_error     # rad, setpoint minus actual
bool heartbeat_ok           # drive heartbeat seen within its timeout
