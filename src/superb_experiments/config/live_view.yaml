# live_view parameters for the real rig (ros2 run superb_experiments bringup rig --live).
# Read-only WebSocket server for the Foxglove app (docs/operating.md). 127.0.0.1: only this
# machine connects; for the lab network put the rig PC's lab address here, or pass
# --params-file live_view=FILE (docs/lab-network.md).
live_view:
  ros__parameters:
    address: 127.0.0.1
    port: 8765
    display_rate: 50.0            # Hz, windows of loadcell/display/min|max|mean|status
    message_backlog: 1024         # messages queued per client (a slow client loses the oldest)
