# Measured state of the swing-board linkage, published by the driver at the control rate.
# SI units (REP-103). Angles follow swingboard_dynamics' conventions (docs/dynamics.md):
# crank angle of AB and rocker angle of DC measured counter-clockwise from the ground line A->D.
std_msgs/Header header

float64 crank_angle                # rad, unwrapped (continues past 2*pi)
float64 crank_velocity             # rad/s
float64 crank_acceleration         # rad/s^2, estimated from the velocity
float64 rocker_angle               # rad
float64 rocker_velocity            # rad/s
float64 board_angle                # rad, board (rocker) angle from its neutral, + = flexion

geometry_msgs/Point board_point_position        # m, point E in the frame at A (x horizontal, y up)
geometry_msgs/Vector3 board_point_velocity      # m/s
geometry_msgs/Vector3 board_point_acceleration  # m/s^2

float64 measured_torque            # N*m at the crank (drive's 0x6077 through the reducer)
float64 commanded_torque           # N*m at the crank the driver applied this cycle

uint8 DRIVE_NOT_READY_TO_SWITCH_ON = 0
uint8 DRIVE_SWITCH_ON_DISABLED = 1
uint8 DRIVE_READY_TO_SWITCH_ON = 2
uint8 DRIVE_SWITCHED_ON = 3
uint8 DRIVE_OPERATION_ENABLED = 4
uint8 DRIVE_QUICK_STOP_ACTIVE = 5
uint8 DRIVE_FAULT_REACTION_ACTIVE = 6
uint8 DRIVE_FAULT = 7
uint8 DRIVE_UNKNOWN = 255
uint8 drive_state

# Latched driver faults (bit set); cleared only by the driver's ~/recover service.
uint32 FAULT_DRIVE_HEARTBEAT_LOST = 1
uint32 FAULT_MASTER_HEARTBEAT_LOST = 2
uint32 FAULT_SYNC_LOST = 4
uint32 FAULT_EMCY = 8
uint32 FAULT_BUS_ERROR = 16
uint32 FAULT_STALE_FEEDBACK = 32
uint32 FAULT_OVER_SPEED = 64
uint32 FAULT_OVER_TORQUE = 128
uint32 FAULT_FOLLOWING_ERROR = 256
uint32 FAULT_ENABLE_TIMEOUT = 512
uint32 FAULT_DRIVE_FAULT = 1024
uint32 fault_flags
uint16 last_emcy_code              # CiA 301 EMCY error code of the last EMCY, 0 if none

# Why torque is withheld right now (not latched): stale command, no fresh OK safety status,
# drive not enabled, controller's torque off.
uint32 INHIBIT_COMMAND_STALE = 1
uint32 INHIBIT_SAFETY_NOT_OK = 2
uint32 INHIBIT_NOT_ENABLED = 4
uint32 INHIBIT_TORQUE_OFF = 8     # the controller gives no torque: power stage off, brake on
uint32 inhibit_flags

bool simulated                     # true when the data come from a simulated drive or plant

# The drive's mode of operation in effect (CiA 402 0x6061) and the position target the driver
# sent it this cycle (CSP: interpolated from the last TorqueCommand; NaN when none is sent).
uint8 DRIVE_MODE_NONE = 0
uint8 DRIVE_MODE_CSP = 8          # cyclic synchronous position: the drive closes position + velocity loops
uint8 DRIVE_MODE_CSV = 9          # cyclic synchronous velocity
uint8 DRIVE_MODE_CST = 10         # cyclic synchronous torque: the host closes the loops
uint8 drive_mode
float64 crank_angle_target         # rad
