"""Linkage physics of the swingboard exercise bed: kinematics, dynamics, forces, stresses, simulation, optimisation."""
