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


def crank_limits_for_board_envelope(linkage, crank_angle: float, flexion: float, extension: float):
    """The drive's software position limits (0x607D) as crank angles: the arc of the stroke the
    crank is on (at ``crank_angle``, unwrapped) where the board stays within ``-extension`` ..
    ``+flexion`` (rad from neutral, margins included by the caller).

    Returns
    -------
    (min, max) rad, unwrapped in the same turn as ``crank_angle``, or None when the envelope
    reaches both dead centres of the mechanism (full swing: the crank may rotate, no limits).

    Raises
    ------
    ValueError
        The board at ``crank_angle`` is outside the envelope (limits would fault the drive at once).
    """
    import math

    low, high = linkage.board_angle_limits()
    board_low, board_high = max(-extension, low), min(flexion, high)
    if board_low <= low and board_high >= high:
        return None
    board = linkage.board_angle(crank_angle)
    if not board_low <= board <= board_high:
        raise ValueError(f"board angle {math.degrees(board):.2f} deg at crank angle {crank_angle:.4f} rad is "
                         f"outside the envelope {-math.degrees(extension):.1f} .. {math.degrees(flexion):.1f} deg")
    stroke = linkage.stroke_of(crank_angle)
    ends = sorted((linkage.crank_angle_for_board_angle(board_low, stroke),
                   linkage.crank_angle_for_board_angle(board_high, stroke)))
    # Both ends lie in one stroke arc; shift that arc by whole turns onto the crank's own turn.
    turns = round((crank_angle - 0.5 * (ends[0] + ends[1])) / (2.0 * math.pi))
    return ends[0] + 2.0 * math.pi * turns, ends[1] + 2.0 * math.pi * turns
