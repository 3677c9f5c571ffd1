# URDF + TF of the linkage (swingboard_view/linkage_state_node.py; docs/live-view.md).
linkage_state_publisher:
  ros__parameters:
    linkage_config: ""     # "" = swingboard_dynamics.default_config() (= config/linkage.yaml); must be the driver's
    publish_rate: 50.0     # Hz of joint-state time: TF messages per second (0 = one per joint state)
