"""superb_experiments: sequencing, recording, replay and analysis of Super-B experiments.

Subpackages only: ``sequencing``, ``recording``, ``analysis``, ``replay``, ``interface_probe``
(docs/architecture.md).
"""
