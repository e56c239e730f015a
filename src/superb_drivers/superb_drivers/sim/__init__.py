"""Simulated devices of the Super-B rig (no ROS): the plant and CiA 402 drives on a CAN bus."""
