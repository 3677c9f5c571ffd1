"""Session recording of the swingboard bed to rosbag2-layout MCAP, replay and session reports."""
