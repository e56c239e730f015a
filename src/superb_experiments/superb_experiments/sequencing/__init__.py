"""ROS-free core of the experiment sequencer: the run spec, profile planning, the state machine.

``sequencer.py`` (the node) and the scripts only translate between ROS and these modules, so the
orchestration is unit-tested with a fake rig (test/test_sequencer_core.py).
"""
