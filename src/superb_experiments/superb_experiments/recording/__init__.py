"""Recording runs to crash-safe rosbag2 bags, and reading them back (docs/recording.md).

Modules: ``node`` (the ``recorder`` executable, the ROS side), ``run`` (its ROS-free start,
drain and stop decisions and the run's metadata), ``parameters`` (its parameters and command
line), ``subscriptions`` (its raw subscriptions), ``services`` (its start/stop services),
``writer`` (the segmented bag writer), ``layout`` (the run folder's files and records),
``drain`` (the wait at a stop until every publisher's last message is in), ``provenance``
(software version and checkout of a run), ``msgtypes`` (topic types and QoS), ``reader``
(open a run, typed reading), ``recover`` (the ``recover_bag`` executable), ``merge`` (the
``merge_bag`` executable: a run's segments into one verified file), ``merge_jobs`` (the
recorder's background merges), ``benchmark`` (recorder CPU, bag sizes, loss at SIGKILL).

This ``__init__`` names the ROS-free API; the node modules import rclpy and are used through
their executables.
"""

from superb_experiments.recording.drain import DrainTopic, StopDrain, header_stamp_ns
from superb_experiments.recording.layout import (
    RecordingError,
    RunExistsError,
    SegmentInfo,
    TopicSpec,
    bag_metadata,
)
from superb_experiments.recording.reader import (
    BagError,
    RunReader,
    custom_types,
    open_run,
    run_typestore,
)
from superb_experiments.recording.recover import Recovery, recover
from superb_experiments.recording.writer import SegmentedBagWriter

__all__ = [
    "BagError",
    "DrainTopic",
    "RecordingError",
    "Recovery",
    "RunExistsError",
    "RunReader",
    "SegmentInfo",
    "SegmentedBagWriter",
    "StopDrain",
    "TopicSpec",
    "bag_metadata",
    "custom_types",
    "header_stamp_ns",
    "open_run",
    "recover",
    "run_typestore",
]
