"""Bring-up of the whole swingboard bed (one command) and the swingboard CLI for systems without ros2cli."""
