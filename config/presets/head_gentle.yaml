# Therapist preset: gentle cervical start (small range, slow, long holds). Load with
#   ros2 param set /trajectory_generator preset head_gentle
# or pass as a second --params-file. Read-only installation settings cannot appear here.
trajectory_generator:
  ros__parameters:
    profile: head
    flexion_deg: 12.0
    extension_deg: 15.0
    board_speed_deg_s: 1.0
    hold_flexion: 5.0
    hold_extension: 5.0
    cycles: 8
    warmup_start_fraction: 0.5
    range_step_deg: 1.0
