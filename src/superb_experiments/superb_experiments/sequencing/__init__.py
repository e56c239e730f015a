"""Running experiments: the run spec, profile planning, the sequencer's state machine, plans.

ROS-free cores: ``spec`` (an experiment and its validation), ``planner`` (profiles and slow
moves from the model), ``core`` (the state machine, unit-tested with a fake rig), ``rig`` (the
``Rig`` protocol it runs against and what they exchange), ``monitor`` (its fault checks and
polling waits), ``plans`` (campaign plan files), ``blockhdr`` (load-cell block headers read from
the raw bytes). ROS side: ``node`` (the ``sequencer`` executable, action ``experiment/run``),
``run_experiment`` and ``run_campaign`` (the ``run_experiment`` and ``campaign`` executables).
The node and the scripts only translate between ROS and the cores.
"""

from superb_experiments.sequencing.core import ExperimentRunner
from superb_experiments.sequencing.planner import Motion, Planner, SlowMoveLimits
from superb_experiments.sequencing.plans import Plan, PlanError, load_plan, parse_plan
from superb_experiments.sequencing.rig import Outcome, Rig, SequencerConfig, State
from superb_experiments.sequencing.spec import Experiment, SpecError, validate

__all__ = [
    "Experiment",
    "ExperimentRunner",
    "Motion",
    "Outcome",
    "Plan",
    "PlanError",
    "Planner",
    "Rig",
    "SequencerConfig",
    "SlowMoveLimits",
    "SpecError",
    "State",
    "load_plan",
    "parse_plan",
    "validate",
]
