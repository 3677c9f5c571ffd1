# Safety monitor verdict at a fixed rate. Its sequence number makes it the heartbeat the driver
# requires before it gives torque: a receiver treats a status older than its timeout, or a
# sequence that does not advance, as STOP.
std_msgs/Header header

uint8 LEVEL_OK = 0
uint8 LEVEL_WARN = 1
uint8 LEVEL_STOP = 2
uint8 level

# IEC 60204-1 stop categories.
uint8 STOP_CATEGORY_0 = 0          # torque off at once
uint8 STOP_CATEGORY_1 = 1          # controlled ramp to standstill, then torque off
uint8 STOP_CATEGORY_2 = 2          # controlled stop, power kept
uint8 STOP_CATEGORY_NONE = 255
uint8 stop_category

bool latched                       # STOP latched until an explicit reset
Fault[] active_faults
uint64 sequence
# HMAC-SHA256 (hex) over sequence, stamp, level, stop_category and latched with the bed's key
# (swingboard_common.safety_auth); torque consumers take only a status whose auth verifies.
string auth
