# End-effector (tip) state computed from joint_states by kinematics_node (frame: see docs/model.md).

std_msgs/Header header
geometry_msgs/Point position        # m
geometry_msgs/Vector3 velocity      # m/s
geometry_msgs/Vector3 acceleration  # m/s^2
float64 acceleration_g              # |acceleration| in units of g = 9.80665 m/s^2
float64[2] theta                    # rad, parallelogram angles theta_1, theta_2
