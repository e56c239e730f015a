"""Recorder measurements (benchmarks); the recorder itself is superb_experiments.recorder."""
