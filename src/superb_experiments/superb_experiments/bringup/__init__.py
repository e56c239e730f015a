"""bringup: start the rig's (or the simulated rig's) graph, drive the driver nodes' lifecycle
transitions over the standard lifecycle services, show their states, stop everything cleanly.

- :mod:`.graph`: which processes each graph has (rig, sim) and their parameter files
  (:mod:`.config`);
- :mod:`.processes`: the child processes (start, logs, ordered bounded stop);
- :mod:`.lifecycle`: a client of a node's ``get_state`` / ``change_state`` services;
- :mod:`.cli`: ``ros2 run superb_experiments bringup rig|sim|state|recover`` (docs/operating.md).
"""

from superb_experiments.bringup.config import RIG_FILES, check_params_file, rig_params_file
from superb_experiments.bringup.graph import Proc, rig_graph, sim_graph

__all__ = ["RIG_FILES", "Proc", "check_params_file", "rig_graph", "rig_params_file",
           "sim_graph"]
