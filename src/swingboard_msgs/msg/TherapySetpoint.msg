# Reference motion from the trajectory generator, at the control rate. SI units.
std_msgs/Header header

float64 crank_angle                # rad, q reference (unwrapped)
float64 crank_velocity             # rad/s, qd reference
float64 crank_acceleration         # rad/s^2, qdd reference
float64 board_angle                # rad, board angle reference from neutral, + = flexion
float64 board_velocity             # rad/s

string profile                     # "head" | "arm"
uint32 cycle_index                 # 0 before the first cycle, then 1..N

uint8 PHASE_IDLE = 0               # holding at rest, no session
uint8 PHASE_TO_START = 1           # moving from rest to the first end position
uint8 PHASE_TO_FLEXION = 2
uint8 PHASE_HOLD_FLEXION = 3
uint8 PHASE_TO_EXTENSION = 4
uint8 PHASE_HOLD_EXTENSION = 5
uint8 PHASE_RETURN_TO_REST = 6
uint8 PHASE_PAUSING = 7            # smooth stop in place
uint8 PHASE_PAUSED = 8
uint8 PHASE_FROZEN = 9             # safety STOP: reference frozen at the measured position
uint8 phase
