"""live_view: the rig's topics served live to the Foxglove app (docs/operating.md).

- :mod:`.reduce`: the load cells reduced for display (min/max/mean and tare per window; numpy
  only);
- :mod:`.cdr`: the load-cell blocks read in place and the display messages packed (numpy only);
- :mod:`.schemas`: the channels' ROS 2 message definitions (rosbags only);
- :mod:`.node`: ``ros2 run superb_experiments live_view``, the WebSocket server, its
  subscriptions and the thread that takes from them.
"""
