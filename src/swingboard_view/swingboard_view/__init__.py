"""The bed seen: the linkage URDF and TF (through swingboard_dynamics) and the Foxglove live view."""
