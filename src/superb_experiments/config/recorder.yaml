# recorder parameters for the real rig (ros2 run superb_experiments bringup rig). bags_root is
# not set here: the bring-up passes the checkout's bags/ (or --bags DIR).
recorder:
  ros__parameters:
    storage: mcap
    segment_duration: 0.5         # s: the most a power loss can cost
    min_free_mb: 500.0
    queue_depth: 2000
    progress_period: 5.0
    fsync: true                   # each closed segment on disk (power-loss safety)
    on_exists: refuse
    stop_drain_timeout: 2.0
