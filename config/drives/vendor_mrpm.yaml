# A second drive description: a drive in another unit system and PDO layout, the way drives of
# other vendors come (velocity, and max motor speed 0x6080, in 0.001 rpm at the crank shaft, a 20-bit encoder, an absolute
# encoder with its zero elsewhere, the motor mounted reversed, vendor TPDOs 3 and 4 transmitting
# until disabled). The emulated drive takes the same units (`emulation` says how it is built), so
# the whole bed runs on it: run.sh --set driver:drive_description:=vendor_mrpm.yaml
drive:
  name: vendor-style drive (20-bit encoder, 0.001 rpm, reversed motor, absolute zero)
  dcf: ../eds/swingboard_drive.eds
  node_id: 5
  bitrate: 1000000
  required_modes: [10]
  interpolation_period: null
  units:
    source: factor_group                  # read 0x608F, 0x6091, 0x60A8, 0x60A9, 0x60AA, 0x6076
    encoder_increments_per_rev: 1048576   # expected 0x608F (a mismatch fails the configure)
    gear_ratio: 10.0                      # expected 0x6091
    rated_torque: 2.0                     # expected 0x6076, N*m
    position_units_per_crank_rev: 10485760        # increments of the motor encoder
    velocity_units_per_crank_rev_s: 60000.0       # 0.001 rpm at the crank shaft (1 rev/s = 60000)
    acceleration_units_per_crank_rev_s2: 1000.0   # 0.001 rev/s^2 at the crank shaft
    max_motor_speed_unit: velocity        # 0x6080 in the velocity unit (0.001 rpm at the crank shaft), not motor rpm
    si_units:
      0x60A8: 0x00B50000                  # increments
      0x60A9: 0xFDB44700                  # 1e-3 rev/min
      0x60AA: 0xFDB40300                  # 1e-3 rev/s^2
  polarity: reversed                      # 0x607E = 0xC0; positive motor torque turns the crank clockwise
  crank_zero: {method: offset, position_offset: 123456789}   # absolute encoder: its value at crank angle 0
  sdo:
    - {index: 0x1005, value: sync_cob_id}
    - {index: 0x1006, value: sync_period}
    - {index: 0x1017, value: heartbeat_producer}
    - {index: 0x1016, sub_index: 1, value: heartbeat_consumer}
    - {index: 0x6007, value: 1}
    - {index: 0x605A, value: 2}
    - {index: 0x605C, value: 0}
    - {index: 0x605D, value: 2, required: false}   # halt: on the quick-stop ramp, then hold
    - {index: 0x605E, value: 0, required: false}
    - {index: 0x6072, value: max_torque}
    - {index: 0x6080, value: max_motor_speed}
    - {index: 0x6085, value: quick_stop_deceleration}
  rpdo:
    1:
      enabled: true
      cob_id: auto
      transmission: 1
      mapping:
        - {index: 0x6071, sub_index: 0}   # target torque first
        - {index: 0x6040, sub_index: 0}
    2: {enabled: false}                   # the drive's default RPDO2: not used (CST only)
  tpdo:
    1:
      enabled: true
      cob_id: 0x190                       # not the default COB-ID
      transmission: 1
      mapping:
        - {index: 0x6041, sub_index: 0}
        - {index: 0x6061, sub_index: 0}
        - {index: 0x603F, sub_index: 0}
        - {index: 0x6077, sub_index: 0}
    2:
      enabled: true
      cob_id: auto
      transmission: 1
      mapping:
        - {index: 0x6064, sub_index: 0}
        - {index: 0x606C, sub_index: 0}
    3: {enabled: false}                   # vendor default TPDOs: disabled, so they do not load the bus
    4: {enabled: false}
  emulation:                              # sim_can: how the emulated drive is built for this description
    motor_reversed: true
    position_at_crank_zero: 123456789
