# Timing tolerances for the SIMULATED bed on a shared, non-real-time computer.
#
# swingboard-session (run.sh) loads this file after each node's own config/<node>.yaml when the
# driver backend is sim_can or plant. The per-node files keep the values meant for the bed's own
# computer; here every node runs as a Python process on a 2-core machine shared with other work,
# whose scheduler was measured to stall a bare sleep loop by up to 0.2 s and a
# node process, with the machine otherwise idle, by up to 0.4 s. Each watchdog below
# still trips on a dead input, only later; the emulated drive and its plant run in the driver's
# process, so a stall of that process stalls the simulated physics with it.
controller:
  ros__parameters:
    max_state_age: 0.5         # s (bed: 0.02)
    setpoint_timeout: 0.5      # s (bed: 0.05)
    safety_timeout: 0.8        # s (bed: 0.1)
driver:
  ros__parameters:
    command_timeout: 0.5       # s (bed: 0.02)
    safety_timeout: 0.8        # s (bed: 0.1)
    setpoint_timeout: 0.5      # s (bed: 0.05)
    stale_hold_cycles: 100     # cycles the last torque is held without fresh TPDOs (bed: 2): the
                               # emulated drive's thread shares the driver process (and its GIL)
                               # with the master; a measured 14 % of cycles were zeroed at 2
    stale_fault_cycles: 600    # cycles (bed: 20)
    rpdo_deadline: 0.6         # s, the emulated drive's RPDO deadline (bed: 0.02)
    heartbeat_timeout_factor: 10.0  # x 50 ms (bed: 3)
    realtime_priority: 0       # normal scheduling (bed: SCHED_FIFO 40): on 2 shared cores a
                               # real-time driver thread starves the controller and generator
safety_monitor:
  ros__parameters:
    hard_board_state_timeout: 1.0      # s, ceiling (bed: 0.2)
    hard_setpoint_timeout: 1.0         # s, ceiling (bed: 0.5)
    hard_torque_command_timeout: 1.0   # s, ceiling (bed: 0.2)
    board_state_timeout: 1.0   # s (bed: 0.1)
    setpoint_timeout: 1.0      # s (bed: 0.2)
    torque_command_timeout: 1.0   # s (bed: 0.1)
    board_acceleration_persistence: 0.1   # s, the shipped hard ceiling (bed: 0.02): the E
                               # acceleration comes from a differentiated velocity, whose spikes
                               # after a scheduling stall are not motion
