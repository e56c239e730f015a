# Specification of a motion profile to plan (angles in rad, SI units).

uint8 MODE_SINGLE_ACTUATOR = 0   # one actuator moves, the other is held (the thesis experiment)
uint8 MODE_END_EFFECTOR = 1      # straight end-effector move via inverse kinematics
uint8 MODE_CHIRP = 2             # frequency sweep of one actuator around start_theta

uint8 mode
uint8 dof                        # 1 or 2: the moving actuator (MODE_SINGLE_ACTUATOR, MODE_CHIRP)
float64[2] start_theta           # rad, parallelogram angles at the start
float64[2] goal_theta            # rad, parallelogram angles at the goal (ignored for MODE_CHIRP)
float64 peak_tip_accel_g         # target peak tip acceleration in g; 0 = use the limits below
float64 max_velocity             # rad/s actuator velocity limit; 0 = model default
float64 max_acceleration         # rad/s^2; 0 = model default
float64 max_jerk                 # rad/s^3; 0 = model default
float64 sample_rate              # Hz, sampling of the returned trajectory; 0 = 1000
float64 chirp_f0                 # Hz, start frequency (MODE_CHIRP)
float64 chirp_f1                 # Hz, end frequency (MODE_CHIRP)
float64 chirp_duration           # s (MODE_CHIRP)
float64 chirp_amplitude          # rad, actuator amplitude (MODE_CHIRP)
string build                     # "balanced" or "unbalanced": the build used for torque checks
