"""Board kinematics of a measured crank state, through swingboard_dynamics.Linkage (the one
source of the linkage physics)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class BoardKinematics:
    rocker_angle: float          # rad
    rocker_velocity: float       # rad/s
    board_angle: float           # rad from neutral, + = flexion
    board_point_position: np.ndarray      # m (x, y) in the frame at A
    board_point_velocity: np.ndarray      # m/s
    board_point_acceleration: np.ndarray  # m/s^2


def board_kinematics(linkage, crank_angle: float, crank_velocity: float, crank_acceleration: float) -> BoardKinematics:
    """Rocker, board angle and board point E motion for the crank state (q, qd, qdd)."""
    rocker_angle = linkage.rocker_angle(crank_angle)
    rocker_rate = linkage.rocker_derivatives(crank_angle)[0]
    position, velocity, acceleration = linkage.board_point_motion(crank_angle, crank_velocity, crank_acceleration)
    return BoardKinematics(rocker_angle, rocker_rate * crank_velocity, linkage.board_angle(crank_angle),
                           position, velocity, acceleration)
