"""The commissioning check (``ros2 run superb_drivers commission``), no ROS: one module per
device kind, :mod:`.drives` (CiA 402 drives over SDO, with :mod:`.pdo` for drive_node's PDO
mapping, :mod:`.watchdog` for the drives' own guards against a silent master and
:mod:`.bus_load` for the load drive_node's cycle makes on the bus) and :mod:`.daq` (the
load-cell DAQ through the production backend and pipeline), the results in
:mod:`.report`, the configuration in :mod:`.settings`, simulated devices for ``--sim`` in
:mod:`.sim`, the command line in :mod:`.cli`. See docs/operating.md.
"""
