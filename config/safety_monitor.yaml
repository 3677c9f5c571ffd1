# safety_monitor parameters (ROS params-file format); docs/safety.md explains every check.
# SI units (rad, m/s, m/s^2, N*m, s); angles also shown in degrees in the comments.
# hard_* are read-only ceilings: they may lower, never raise, the ceilings shipped in
# swingboard_controller/safety_monitor.py. Each settable limit is ranged [minimum, its hard ceiling];
# narrowing applies at once, widening is refused while a session runs.
safety_monitor:
  ros__parameters:
    publish_rate: 100.0
    diagnostics_rate: 1.0
    intake_period: 0.05            # s, longest wait of the intake thread (it wakes on every input message)
    linkage_config: ""
    patient_load_mass: -1.0        # kg; -1 = the linkage design's load
    patient_load_distance: 0.4     # m, used when patient_load_mass >= 0
    realtime_priority: 45          # SCHED_FIFO priority asked for: above the driver's 40 and the normal control nodes; 0 = do not ask
    priority_nice: -10             # nice asked for when SCHED_FIFO is refused; the log says what was granted
    # Settable limits.
    board_flexion_limit: 0.4886921905584123    # rad (28 deg)
    board_extension_limit: 0.6632251157578453    # rad (38 deg)
    board_range_margin: 0.05235987755982989    # rad (3 deg)
    max_board_speed: 1.0    # m/s
    max_board_acceleration: 4.903325    # m/s^2
    board_acceleration_persistence: 0.02    # s
    max_commanded_torque: 35.0    # N*m
    max_measured_torque: 38.0    # N*m
    measured_torque_persistence: 0.01    # s
    max_tracking_error: 0.08726646259971647    # rad (5 deg)
    tracking_error_persistence: 0.05    # s
    max_interaction_torque: 15.0    # N*m
    interaction_torque_persistence: 0.2    # s
    board_state_timeout: 0.1    # s
    setpoint_timeout: 0.2    # s
    torque_command_timeout: 0.1    # s
    plausible_crank_velocity: 35.0    # rad/s
    plausible_crank_acceleration: 2000.0    # rad/s^2
    crank_angle_jump_tolerance: 0.02    # rad
    crank_velocity_jump_tolerance: 2.0    # rad/s
    warn_fraction: 0.9    # 1
    max_monitor_gap: 0.1    # s; the monitor not running longer than this is fault 901 (Category 0)
    # Hard ceilings (read-only).
    hard_board_flexion_limit: 0.5585053606381855    # rad (32 deg)
    hard_board_extension_limit: 0.7330382858376184    # rad (42 deg)
    hard_board_range_margin: 0.08726646259971647    # rad (5 deg)
    hard_max_board_speed: 1.0    # m/s
    hard_max_board_acceleration: 4.903325    # m/s^2
    hard_board_acceleration_persistence: 0.1    # s
    hard_max_commanded_torque: 40.0    # N*m
    hard_max_measured_torque: 45.0    # N*m
    hard_measured_torque_persistence: 0.05    # s
    hard_max_tracking_error: 0.17453292519943295    # rad (10 deg)
    hard_tracking_error_persistence: 0.2    # s
    hard_max_interaction_torque: 25.0    # N*m
    hard_interaction_torque_persistence: 0.5    # s
    hard_board_state_timeout: 0.2    # s
    hard_setpoint_timeout: 0.5    # s
    hard_torque_command_timeout: 0.2    # s
    hard_plausible_crank_velocity: 60.0    # rad/s
    hard_plausible_crank_acceleration: 5000.0    # rad/s^2
    hard_crank_angle_jump_tolerance: 0.1    # rad
    hard_crank_velocity_jump_tolerance: 10.0    # rad/s
    hard_warn_fraction: 1.0    # 1
    hard_max_monitor_gap: 0.2    # s
