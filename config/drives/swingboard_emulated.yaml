# Drive description of the bed's drive as the emulated drive (sim_can) implements it: the default
# (driver parameter drive_description). Format and checks: docs/driver.md, "Bringing up a new
# drive". Values in the drive's own units; names in `sdo` are values the driver derives from its
# parameters (drive_description.DERIVED_VALUES).
drive:
  name: swingboard emulated drive (CST, encoder increments)
  dcf: ../eds/swingboard_drive.eds        # EDS or DCF, relative to this file
  node_id: 2
  bitrate: 1000000
  required_modes: [10]                    # checked against 0x6502 (bit n-1 = mode n), with the driver's mode
  interpolation_period: null              # s, 0x60C2: null = the SYNC period (cycle_period), written by the driver
  units:
    source: description                   # the factors below (factor_group: read them from the drive)
    encoder_increments_per_rev: 131072    # 0x608F, checked at configure
    gear_ratio: 10.0                      # 0x6091, motor revolutions per crank revolution
    rated_torque: 1.27                    # N*m at the motor, 0x6076 (mN*m), checked at configure
    # position, velocity and acceleration: encoder increments (per s, per s^2)
    max_motor_speed_unit: motor_rpm       # 0x6080 in rpm at the motor shaft (CiA 402); or velocity (0x606C's unit)
  polarity: normal                        # 0x607E untouched (reversed: 0xC0 and torque negated)
  crank_zero: {method: offset, position_offset: 0}   # position value at crank angle 0
  sdo:                                    # written in this order before NMT start
    - {index: 0x1005, value: sync_cob_id}
    - {index: 0x1006, value: sync_period}
    - {index: 0x1017, value: heartbeat_producer}
    - {index: 0x1016, sub_index: 1, value: heartbeat_consumer}
    - {index: 0x6007, value: 1}           # abort connection: fault when the master's heartbeat is lost
    - {index: 0x605A, value: 2}           # quick stop: ramp (0x6085), then switch on disabled
    - {index: 0x605C, value: 0}           # disable operation: power stage off at once
    - {index: 0x605E, value: 0, required: false}   # fault reaction: power stage off at once (brake)
    - {index: 0x6072, value: max_torque}
    - {index: 0x6080, value: max_motor_speed}
    - {index: 0x6085, value: quick_stop_deceleration}
  rpdo:                                   # one map for CSP, CSV and CST (driver parameter mode)
    1:
      enabled: true
      cob_id: auto                        # 0x200 + node id
      transmission: 1                     # synchronous, every SYNC
      # event_timer: the driver's rpdo_deadline (the drive's deadline on the controlword's PDO)
      mapping:
        - {index: 0x6040, sub_index: 0}   # controlword
        - {index: 0x607A, sub_index: 0}   # target position (CSP)
        - {index: 0x60B2, sub_index: 0}   # torque offset (feed-forward in CSP/CSV, additive in CST)
    2:
      enabled: true
      cob_id: auto                        # 0x300 + node id
      transmission: 1
      mapping:
        - {index: 0x60B1, sub_index: 0}   # velocity offset (feed-forward in CSP, the command in CSV)
        - {index: 0x6071, sub_index: 0}   # target torque (CST)
  tpdo:
    1:
      enabled: true
      cob_id: auto
      transmission: 1
      mapping:
        - {index: 0x6041, sub_index: 0}   # statusword
        - {index: 0x6064, sub_index: 0}   # position actual value
        - {index: 0x6077, sub_index: 0}   # torque actual value
    2:
      enabled: true
      cob_id: auto
      transmission: 1
      mapping:
        - {index: 0x606C, sub_index: 0}   # velocity actual value
        - {index: 0x603F, sub_index: 0}   # error code
        - {index: 0x6061, sub_index: 0}   # modes of operation display
    3: {enabled: false}                   # not used by the bed: disabled, so they do not load the bus
    4: {enabled: false}
