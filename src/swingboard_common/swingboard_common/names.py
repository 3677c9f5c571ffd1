"""Topic, service and node names every swingboard node and tool uses (fixed; see docs/architecture.md).

Topics and services live under ``/swingboard/``; per-node services are private (``~/...``) so
they read ``/<node>/<service>`` on the graph, the way ros2_canopen names ``/driver/init``.
"""

NAMESPACE = "/swingboard"

# Node names (= executable names).
TRAJECTORY_GENERATOR = "trajectory_generator"
CONTROLLER = "controller"
SAFETY_MONITOR = "safety_monitor"
DRIVER = "driver"
RECORDER = "recorder"
LINKAGE_STATE_PUBLISHER = "linkage_state_publisher"  # URDF + TF of the linkage (swingboard_view)
FOXGLOVE_BRIDGE = "foxglove_bridge"                  # Foxglove WebSocket server (swingboard_view)

# Topics.
SETPOINT = NAMESPACE + "/setpoint"                  # swingboard_msgs/TherapySetpoint, 1 kHz
TORQUE_COMMAND = NAMESPACE + "/torque_command"      # swingboard_msgs/TorqueCommand, 1 kHz
BOARD_STATE = NAMESPACE + "/board_state"            # swingboard_msgs/BoardState, 1 kHz
JOINT_STATES = NAMESPACE + "/joint_states"          # sensor_msgs/JointState (crank joint)
CONTROLLER_STATE = NAMESPACE + "/controller_state"  # swingboard_msgs/ControllerState, 1 kHz
LOAD_ESTIMATE = NAMESPACE + "/load_estimate"        # swingboard_msgs/LoadEstimate
SAFETY_STATUS = NAMESPACE + "/safety_status"        # swingboard_msgs/SafetyStatus, 100 Hz
SESSION_STATUS = NAMESPACE + "/session_status"      # swingboard_msgs/SessionStatus, 10 Hz
HAND_SWITCH = NAMESPACE + "/hand_switch"            # std_msgs/Bool, true = patient pressed STOP
EVENTS = NAMESPACE + "/events"                      # std_msgs/String, human-readable events
TF = "/tf"                                          # tf2_msgs/TFMessage, every link of the linkage
ROBOT_DESCRIPTION = "/robot_description"            # std_msgs/String (URDF), latched
DIAGNOSTICS = "/diagnostics"                        # diagnostic_msgs/DiagnosticArray
PARAMETER_EVENTS = "/parameter_events"              # rcl_interfaces/ParameterEvent (every node)
ROSOUT = "/rosout"                                  # rcl_interfaces/Log (every node)

# The type of every topic of the bed (what the recorder subscribes at start, before any publisher
# exists, so a short-lived publisher's first message is recorded too).
TOPIC_TYPES = {
    SETPOINT: "swingboard_msgs/msg/TherapySetpoint",
    TORQUE_COMMAND: "swingboard_msgs/msg/TorqueCommand",
    BOARD_STATE: "swingboard_msgs/msg/BoardState",
    JOINT_STATES: "sensor_msgs/msg/JointState",
    CONTROLLER_STATE: "swingboard_msgs/msg/ControllerState",
    LOAD_ESTIMATE: "swingboard_msgs/msg/LoadEstimate",
    SAFETY_STATUS: "swingboard_msgs/msg/SafetyStatus",
    SESSION_STATUS: "swingboard_msgs/msg/SessionStatus",
    HAND_SWITCH: "std_msgs/msg/Bool",
    EVENTS: "std_msgs/msg/String",
    DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    PARAMETER_EVENTS: "rcl_interfaces/msg/ParameterEvent",
    ROSOUT: "rcl_interfaces/msg/Log",
}
# Topics whose publishers keep their last message for late joiners (qos.LATCHED).
LATCHED_TOPICS = (SESSION_STATUS, LOAD_ESTIMATE)

# Services (global, under /swingboard).
SESSION_START = NAMESPACE + "/session/start"        # swingboard_msgs/srv/Command
SESSION_PAUSE = NAMESPACE + "/session/pause"
SESSION_RESUME = NAMESPACE + "/session/resume"
SESSION_STOP = NAMESPACE + "/session/stop"
LOAD_REVERSAL = NAMESPACE + "/session/load_reversal"  # controller -> generator, with the reason
EMERGENCY_STOP = NAMESPACE + "/safety/emergency_stop"  # therapist's stop, Category 1
SAFETY_RESET = NAMESPACE + "/safety/reset"          # refused while a cause is present

# Driver services (private to the driver node: /driver/init, ...), std_srvs/Trigger.
DRIVER_INIT = "~/init"
DRIVER_ENABLE = "~/enable"
DRIVER_HALT = "~/halt"
DRIVER_RECOVER = "~/recover"
DRIVER_INJECT_FAULT = "~/inject_fault"            # swingboard_msgs/srv/InjectFault (sim_can, fault_injection)

# Frames (header.frame_id; the same names as the linkage URDF/TF of swingboard_view).
FRAME_GROUND = "base_link"    # the linkage's ground frame: origin at the crank pivot A, x horizontal,
                              # y up, z out of the linkage plane; positions of E, crank/board angles
                              # and the crank torque (about z at A) are in it
FRAME_ROCKER = "rocker_link"  # fixed on the rocker DC, origin at D, x along the rocker (load distance)
# Status messages without spatial data (SafetyStatus, SessionStatus) leave frame_id empty.

# Joint names (sensor_msgs/JointState).
CRANK_JOINT = "crank_joint"                         # the driven crank AB, angle unwrapped
