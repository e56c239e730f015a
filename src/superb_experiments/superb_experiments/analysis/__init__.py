"""Offline analysis of recorded Super-B runs (rosbags only, no ROS running).

Modules: ``bagsource`` (open a run, typed message stream), ``streams`` (bounded-memory
accumulators), ``run`` (per-run figures), ``sweep`` (frequency response), ``campaign``
(matching and reductions), ``report`` (tables, JSON), ``plots`` (figures). Definitions of every
reported figure: docs/analysis.md.
"""
