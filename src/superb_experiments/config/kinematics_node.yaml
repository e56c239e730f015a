# kinematics_node parameters for the real rig (ros2 run superb_experiments bringup rig).
kinematics_node:
  ros__parameters:
    params: superb                # the Super-B model (superb_kinematics/params)
    counter_mass_reading: corrected
    joint_names: [actuator_1, actuator_2]
