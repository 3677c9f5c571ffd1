"""Shared ROS 2 plumbing of the swingboard nodes: topic and service names, QoS, parameter declaration, node entry points."""
