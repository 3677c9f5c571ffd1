# Crank torque command from the controller, at the control rate. N*m at the crank (after the reducer).
std_msgs/Header header

float64 torque                     # total command after saturation
float64 feedforward_torque         # model-based part (inverse dynamics at the reference)
float64 feedback_torque            # PID part
bool saturated                     # true when a torque or torque-rate limit clipped the command
bool torque_off                    # true: no torque is given (why: ControllerState); the driver
                                   # then keeps the power stage off, so the holding brake carries the board
string source                      # who computed it, e.g. "controller/ff_pid"
