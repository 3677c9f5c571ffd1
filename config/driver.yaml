# Parameters of the swingboard CiA 402 servo driver (ros2 params-file format). SI units;
# torques N*m at the crank unless the name says otherwise. Descriptions: docs/driver.md or
# `ros2 param describe /driver <name>`. Values apply at configure.
driver:
  ros__parameters:
    backend: sim_can             # socketcan (the bed) | sim_can (emulated drive) | plant (no CAN)
    autostart: false             # configure + activate at start-up (run.sh sets true)
    allow_sim_fallback: false    # socketcan unavailable: true = simulated plant (loudly), false = fail
    can_interface: socketcan
    can_channel: can0
    can_bitrate: 1000000         # must equal the drive description's bitrate
    can_host: 127.0.0.1          # socketcand only (loopback)
    can_port: 29536              # socketcand only
    drive_description: swingboard_emulated.yaml   # config/drives/: EDS, node id, SDO writes, PDOs, units
    candump_log: ""              # e.g. /tmp/driver.candump.log
    master_node_id: 1
    cycle_period: 0.001          # s, SYNC period
    control_period: 0.004        # s, host control period: in simulation one lockstep step (4 SYNC cycles)
    lockstep_stall_limit: 2.0    # s WALL CLOCK, simulation only: a step waits this long for an answer, then goes on
    lockstep_startup_timeout: 30.0  # s wall clock, simulation only: time stays at 0 until the participants are up
    lockstep_observers: ["recorder"]  # simulation only: nodes that subscribe the board state before time starts
    realtime_factor: 1.0         # simulation only: simulated s per wall s (0 = as fast as possible; run.sh --realtime-factor)
    drive_heartbeat_period: 0.05 # s
    master_heartbeat_period: 0.05
    heartbeat_timeout_factor: 3.0
    rpdo_deadline: 0.02          # s
    max_torque: 34.0             # N*m at the crank (swingboard_dynamics crank_torque_limit: 3.8 N*m x 10 x 0.9)
    over_torque: 38.0            # N*m at the crank, the motor peak through the reducer
    over_speed: 2.5              # rad/s at the crank (~24 rpm)
    following_window: 0.2        # rad
    following_time: 0.1          # s
    stale_hold_cycles: 2
    stale_fault_cycles: 20       # the simulated bed (lockstep) uses the bed's value too
    enable_timeout: 1.0          # s
    fault_reaction_timeout: 1.0  # s, a fault reset waits this long for the drive to leave Fault reaction active
    reset_check_time: 0.1        # s, after the reset the drive must leave Fault within this
    recover_window: 0.1          # s, a recover is refused only if a cause stays present this long
    emcy_decision_time: 0.01     # s, an EMCY waits this long for the statusword to say fault or warning
    stale_reaction: halt         # halt (bit 8, drive holds powered) | quick_stop, on a stale/torque-off command
    quick_stop_deceleration: 4.0 # rad/s^2 at the crank
    drive_mode: csp              # csp (the drive closes position + velocity loops on the host's target, velocity and torque feed-forward) | cst (host FF+PID, the paper's scheme) | csv
    position_loop_gain: 20.0     # 1/s, the drive's position loop (0x60FB:1)
    velocity_loop_gain: 15.0     # N*m/(rad/s) at the crank, the drive's velocity loop (0x60F9:1 at the motor = / gear_ratio^2)
    velocity_loop_integral_time: 0.05  # s (0x60F9:2)
    following_error_window: 0.1  # rad at the crank, the drive's own window in CSP (0x6065)
    following_error_timeout: 0.02 # s (0x6066)
    position_limit_min: 0.0      # rad at the crank, software position limits 0x607D (min >= max = off)
    position_limit_max: 0.0
    board_limit_flexion_deg: 23.0  # 0x607D from the board envelope on the crank's stroke: the session's range (trajectory_generator
    board_limit_extension_deg: 25.0 #   20/22 deg) + 3 deg (the monitor's board_range_margin); 0 = off (full swing: the crank rotates)
    command_hold_time: 0.5       # s, CSP: a late host: the target comes to rest (at quick_stop_deceleration) and is held, then the brake
    command_join_time: 0.1       # s, CSP: the first target after a stale spell (or on enable) joins the target sent, critically damped
    command_timeout: 0.02        # s
    safety_timeout: 0.1          # s
    setpoint_timeout: 0.05       # s
    linkage_config: ""           # "" = swingboard_dynamics.default_config() (= config/linkage.yaml)
    patient_load_mass: -1.0      # kg, simulated load; -1 = the design's load
    patient_load_distance: 0.40  # m
    initial_crank_angle: 0.0     # rad, simulated bed at power-up
    joint_state_decimation: 10
    realtime_priority: 40        # SCHED_FIFO for the 1 kHz threads (0 = normal scheduling)
    realtime_cpu: -1             # pin those threads to one CPU (-1 = no pinning; benefit not shown)
