# Parameters of the simulated rig (ros2 run superb_drivers sim_rig --ros-args --params-file ...).
sim_rig:
  ros__parameters:
    build: balanced               # balanced | unbalanced
    params_set: superb
    start_pose: psi_2             # psi_2 (theta 45, 150 deg) | psi_1 (30, 135) | "th1,th2"
    auto_confirm_lock: true
    with_loadcells: true
    relaxed_timeouts: true        # drive_node timeouts 1 s / RPDO deadline 0.5 s (shared CPU)
    drive_node_ids: [1, 2]
    sync_rate: 500.0              # Hz, the simulated bus (hardware drive_node default 1000)
drive_node:
  ros__parameters:
    following_error_limit: 0.05
    lock_tolerance: 0.002
