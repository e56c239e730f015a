# loadcell_node parameters for the real rig (ros2 run superb_experiments bringup rig). The
# calibration itself is config/loadcells.yaml (calibration_file "" = that file, installed with the
# package). The DAQ has a CAN FD adapter of its own (can1): the drives' bus (can0, classic CAN at
# 1 Mbit/s) cannot carry the DAQ's 64-byte frames at 10 kHz.
loadcell_node:
  ros__parameters:
    interface: socketcan
    channel: can1
    fd: true
    bitrate: 0                    # 0 = as set by `ip link` (socketcan)
    data_bitrate: 0
    arbitration_id: 160           # 0x0A0, the DAQ's sample frames
    sample_rate: 10000.0          # Hz
    block_size: 100               # samples per loadcell/blocks message (100 Hz of blocks)
    calibration_file: ""          # "" = config/loadcells.yaml installed with the package
    wrench_decimation: 100        # samples per loadcell/wrench message
    poll_period: 0.02
    link_timeout: 0.25            # s without a frame = DAQ link down
    tare_duration: 0.5
    tare_history: 5.0
    tare_max_std: 0.3
    tare_max_peak_to_peak: 2.5
    motion_velocity_threshold: 0.01
    drive_state_timeout: 0.5
    configure_timeout: 1.0        # s configure waits for the DAQ's first frame
    configure_retry_period: 2.0   # s between configure attempts while the DAQ is off
    frame_id: loadcell_link
