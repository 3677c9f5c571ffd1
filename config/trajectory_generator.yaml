# trajectory_generator parameters (ROS params-file format); docs/trajectory.md explains each.
# Degrees only in *_deg names (board angle from neutral, + = flexion); times in s.
# The shipped linkage (config/linkage.yaml) swings +/-25.9 deg between its dead centres, less than
# the paper's 28 deg flexion / 38 deg extension (the head profile's defaults). With
# range_limit_policy "reject" such a range is refused with the reason, so this file sets a range
# the shipped mechanism reaches. Set flexion_deg/extension_deg beyond the reach together with
# range_limit_policy "clamp" to run the full swing (continuous crank rotation).
trajectory_generator:
  ros__parameters:
    control_rate: 250.0           # Hz, TherapySetpoint on wall time (= 1 / driver control_period); on sim time one per BoardState
    status_rate: 10.0             # Hz, SessionStatus
    linkage_config: ""            # "" = swingboard_dynamics default_config() (= config/linkage.yaml)
    safety_timeout: 0.5           # s, a SafetyStatus older than this counts as STOP
    require_safety_ok: true
    presets_directory: ""         # "" = $SWINGBOARD_ROOT/config/presets
    preset: ""
    course_id: ""                 # patient/course id (no personal data); swingboard-session --course-id
    profile: head
    flexion_deg: 20.0
    extension_deg: 22.0
    rest_deg: 0.0
    speed_mode: board_speed       # board_speed | cycle_period
    board_speed_deg_s: 2.0        # 120 deg/min
    cycle_period: 60.0
    hold_flexion: 2.0
    hold_extension: 2.0
    cycles: 10                    # 0 = not bounded by a count
    session_duration: 0.0         # s, 0 = not bounded by time
    warmup_start_fraction: 0.5
    range_step_deg: 2.0
    reversal_range_fraction: 0.5
    reversal_cycles: 3
    stop_time: 1.0
    range_limit_policy: reject    # reject | clamp
    # Installation settings (read-only): envelope, dead-centre margin, board point E limits.
    envelope_flexion_deg: 45.0
    envelope_extension_deg: 45.0
    dead_centre_margin_deg: 1.0
    max_board_point_speed: 1.0            # m/s
    max_board_point_acceleration: 4.903325  # m/s^2 (0.5 g)
    max_board_point_jerk: 100.0           # m/s^3
