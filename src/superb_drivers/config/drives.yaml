# drive_node parameters for the real rig (two ETEL RTMBi140-100 on one CAN bus): the file the
# rig bring-up (ros2 run superb_experiments bringup rig) and the commissioning check use.
# Same file works in simulation: sim_rig overrides interface/channel/node_ids itself.
drive_node:
  ros__parameters:
    interface: socketcan          # python-can interface of the drive bus
    channel: can0
    bitrate: 1000000
    node_ids: [1, 2]              # CANopen node ids, in joint order
    joint_names: [actuator_1, actuator_2]
    eds_path: ""                  # "" = config/etel_cia402.eds installed with the package
    master_node_id: 127           # our heartbeat COB-ID 0x77F
    sync_rate: 1000.0             # Hz, SYNC and setpoint rate
    sync_clock: auto              # wall on a real bus; lock-stepped against simulated drives
    joint_state_rate: 250.0
    state_rate: 20.0
    params_set: superb            # model for the actuator ranges
    range_margin: 0.02            # rad kept free at both ends of each range
    velocity_limit: 0.0           # 0 = model actuator limit (30 rad/s)
    acceleration_limit: 3000.0    # rad/s^2
    torque_limit: 0.0             # 0 = model limit (131 Nm)
    following_error_limit: 0.05   # rad -> quick stop
    drive_following_error_window: 0.2
    lock_tolerance: 0.002         # rad a locked axis may move
    start_tolerance: 0.01
    drive_heartbeat_period: 0.02
    drive_heartbeat_timeout: 0.2
    master_heartbeat_period: 0.02
    drive_consumer_timeout: 0.2   # drives stop 200 ms after our last heartbeat
    rpdo_deadline: 0.05           # drives stop 50 ms after the last setpoint
    quick_stop_deceleration: 1000.0  # rad/s^2, 0x6085 and the stop's hardest ramp
    cancel_deceleration: 200.0    # rad/s^2, the stop's gentlest ramp (cancel, DISABLE)
    servo_gains: [0.0]            # [0] = keep the drive's own PID gains
    auto_confirm_lock: false      # real hardware: the operator confirms the lock
    setpoint_batch: 50            # cycles per drive/setpoints burst
    auto_recover: false           # real hardware: the operator recovers after a drive reboot
    configure_retry_period: 2.0   # s between configure attempts while the drives are off
