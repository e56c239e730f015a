"""superb_kinematics."""
