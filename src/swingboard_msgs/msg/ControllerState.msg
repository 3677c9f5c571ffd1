# Controller internals for recording and tuning, at the control rate. SI units.
std_msgs/Header header

string mode                        # "ff_pid" | "pid_only" | "ff_only"
float64 crank_angle_error          # rad, reference - measured
float64 crank_velocity_error       # rad/s
float64 board_angle_error          # rad

# Feed-forward breakdown, N*m at the crank (swingboard_dynamics inverse dynamics).
float64 inertial_torque
float64 gravity_torque
float64 damping_torque
float64 spring_torque
float64 friction_torque
float64 coulomb_torque

# Feedback parts, N*m.
float64 proportional_torque
float64 integral_torque
float64 derivative_torque

float64 interaction_torque         # measured minus model torque (patient resistance), N*m
string zero_torque_reason          # empty while torque is given, else why it is zero
