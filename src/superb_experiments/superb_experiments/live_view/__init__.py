"""live_view: the rig's topics served live to the Foxglove app (docs/operating.md).

- :mod:`.reduce`: the load cells reduced for display (min/max/mean per window; numpy only);
- :mod:`.schemas`: the channels' ROS 2 message definitions and the display stream's CDR
  (rosbags only);
- :mod:`.node`: ``ros2 run superb_experiments live_view``, the WebSocket server and its
  subscriptions.
"""
