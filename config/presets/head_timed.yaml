# Therapist preset: 20-minute cervical session, cycles set by period.
trajectory_generator:
  ros__parameters:
    profile: head
    flexion_deg: 18.0
    extension_deg: 20.0
    speed_mode: cycle_period
    cycle_period: 45.0
    hold_flexion: 3.0
    hold_extension: 3.0
    cycles: 0
    session_duration: 1200.0
