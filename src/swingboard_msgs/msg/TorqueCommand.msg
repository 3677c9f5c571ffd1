# Crank torque command from the controller, at the control rate. N*m at the crank (after the reducer).
std_msgs/Header header

float64 torque                     # total command after saturation
float64 feedforward_torque         # model-based part (inverse dynamics at the reference)
float64 feedback_torque            # PID part
bool saturated                     # true when a torque or torque-rate limit clipped the command
bool torque_off                    # true: no torque is given (why: ControllerState); the driver
                                   # then keeps the power stage off, so the holding brake carries the board
string source                      # who computed it, e.g. "controller/ff_pid"

# Position and velocity of the host period for a drive that closes the loops itself (CiA 402
# CSP): the driver interpolates crank_angle_target + crank_velocity_feedforward * t between
# commands at its SYNC rate, sends the velocity as the drive's velocity offset and `torque` as
# its torque offset (feed-forward). A drive in CST uses `torque` alone. NaN target: none (CSP then
# holds). The driver refuses a target farther than its following window from the measured crank.
float64 crank_angle_target           # rad at the crank, unwrapped (the reference of this host period)
float64 crank_velocity_feedforward   # rad/s at the crank
