# State of the drive system (both axes and the bus), published by drive_node.

std_msgs/Header header
bool armed                  # motion allowed (explicit enable given, no fault)
bool running_profile        # a RunProfile goal is executing
DriveAxisState[] axes
uint32 malformed_frames     # CAN frames that could not be decoded, since start
uint32 unexpected_frames    # frames with an unexpected COB-ID, since start
uint32 lost_sync_cycles     # SYNC periods missed by the setpoint loop, since start
float64 sync_period         # s, nominal SYNC / setpoint period
bool simulated_bus          # the drive bus leads to the project's simulated drives (interface virtual, unix or unix-p2p): only then may locks be confirmed automatically
