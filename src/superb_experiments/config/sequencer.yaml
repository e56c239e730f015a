# sequencer parameters for the real rig (ros2 run superb_experiments bringup rig). bags_root is
# not set here: the bring-up passes the same folder as the recorder's.
sequencer:
  ros__parameters:
    auto_confirm_locks: false     # real rig: the operator confirms every mechanical lock
    model_params: superb
    drive_timeout: 0.5            # s without drive/state = drive_node lost
    loadcell_timeout: 0.5         # s without loadcell/blocks = DAQ lost
    preflight_window: 0.5
    min_free_mb: 500.0
    pre_roll: 0.3
    flush_time: 0.2
