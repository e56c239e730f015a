"""Load-cell DAQ core (no ROS): frame layout, counter tracking, calibration, tare, clock, blocks."""
