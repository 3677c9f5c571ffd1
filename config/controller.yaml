# Parameters of the swingboard model-based controller (ros2 params-file format). SI units;
# torques N*m at the crank (after the 10:1 reducer). Descriptions and how the gains were chosen:
# docs/controller.md, or `ros2 param describe /controller <name>`.
controller:
  ros__parameters:
    linkage_config: ""               # "" = swingboard_dynamics defaults (= config/linkage.yaml)
    mode: ff_pid                     # ff_pid | pid_only | ff_only: the host law when the drive is in CST
    outer_correction: false          # drive in CSP/CSV: keep the host PID as an outer correction (true) or send the feed-forward alone
    # PID designed for a 3 Hz closed-loop bandwidth with critical damping at the board neutral,
    # I_eq = 0.191 kg m^2 (head load, rotor reflected): Kp = I w^2, Kd = 2 I w, Ki = Kp w / 10;
    # kept below the ~4.5 Hz structural mode the paper reports. The feed-forward does the tracking.
    proportional_gain: 68.0          # N*m/rad
    integral_gain: 128.0             # N*m/(rad*s)
    derivative_gain: 7.2             # N*m*s/rad
    derivative_filter_time: 0.002    # s
    integral_limit: 10.0             # N*m
    torque_limit: 34.0               # N*m, = the driver's max_torque (motor limit 34.2 through the reducer)
    torque_rate_limit: 2000.0        # N*m/s
    transition_time: 0.2             # s, bumpless blend on enable / gain / mode changes
    max_time_step: 0.012             # s, 3 host periods of the driver's 4 ms control_period (one period must fit)
    max_state_age: 0.02              # s, older BoardState -> zero torque
    setpoint_timeout: 0.05           # s
    safety_timeout: 0.1              # s, SafetyStatus stamp age / sequence not advancing
    watchdog_period: 0.01            # s
    # Nominal patient loads (the setpoint's profile picks one); the load's radius of gyration
    # about its own centre of mass is the linkage config's load (0.02 kg m^2 / 4.5 kg).
    patient_load_mass: -1.0          # kg; -1 = the profile's nominal load (head 4.5, arm 3.0)
    patient_load_distance: -1.0      # m from D along the rocker; -1 = nominal (head 0.40, arm 0.35)
    adaptation_enabled: false        # use the online load estimate in the feed-forward
    identification_memory_time: 20.0 # s
    excitation_threshold: 0.1        # N*m
    interaction_threshold: 3.0       # N*m at the crank (~8-10 N*m at the rocker)
    interaction_hold_time: 0.3       # s
    interaction_filter_time: 0.02    # s
    interaction_cooldown: 5.0        # s
    interaction_torque_source: measured   # measured | commanded
    load_reversal_enabled: true
    load_estimate_period: 0.1        # s
