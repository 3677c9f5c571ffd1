# Therapy session status from the trajectory generator, at 10 Hz.
std_msgs/Header header

uint8 STATE_IDLE = 0
uint8 STATE_WARMUP = 1
uint8 STATE_RUNNING = 2
uint8 STATE_PAUSING = 3
uint8 STATE_PAUSED = 4
uint8 STATE_RETURNING = 5          # session over or stopped: moving to the rest position
uint8 STATE_FAULTED = 6
uint8 state
string state_name

string profile
string crank_mode                  # "continuous" | "oscillating"
uint32 cycle                       # current cycle, 1-based; 0 before the first
uint32 cycles_total                # 0 when the session is bounded by duration
float64 elapsed                    # s since start
float64 remaining                  # s, estimated; -1 when unknown
float64 range_flexion              # rad, current flexion end (board angle from neutral)
float64 range_extension            # rad, current extension end (negative board angle)
string last_event
uint64 sequence                    # increases with every message
# HMAC-SHA256 (hex) over sequence, stamp and state with the bed's key (swingboard_common.safety_auth):
# the safety monitor and the controller take the session state (which gates widening a limit) only
# from an authentic status.
string auth
