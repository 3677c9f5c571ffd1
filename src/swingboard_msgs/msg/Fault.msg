# One active safety fault.
uint16 code                        # stable numeric code, see docs/safety.md
string name                        # short machine name, e.g. "board_speed"
string text                        # human-readable cause with the measured value and the limit
uint8 level                        # SafetyStatus.LEVEL_*
uint8 stop_category                # SafetyStatus.STOP_CATEGORY_*
builtin_interfaces/Time since      # when it first tripped
