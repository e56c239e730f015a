"""Replaying a recorded run on its topics (the ``replay`` executable, docs/recording.md)."""

from superb_experiments.replay.node import Replayer, replay_qos

__all__ = ["Replayer", "replay_qos"]
