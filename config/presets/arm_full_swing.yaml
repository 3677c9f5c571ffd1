# Therapist preset: arm board through the mechanism's full swing (continuous crank rotation),
# the range clamped to the reach of the installed linkage.
trajectory_generator:
  ros__parameters:
    profile: arm
    flexion_deg: 40.0
    extension_deg: 40.0
    range_limit_policy: clamp
    board_speed_deg_s: 3.0
    hold_flexion: 0.0
    hold_extension: 0.0
    cycles: 20
    warmup_start_fraction: 0.6
    range_step_deg: 3.0
# The full swing rotates the crank: the drive's software position limits (0x607D, from the board
# envelope of the default head range) must be off.
driver:
  ros__parameters:
    board_limit_flexion_deg: 0.0
    board_limit_extension_deg: 0.0
