"""Kinematics of the swing-board crank-rocker (position, derivatives, dead centres, inverse).

Conventions (docs/dynamics.md): frame at A, x horizontal, y up. D lies at ``ground`` along the
ground line, inclined ``ground_angle`` (counter-clockwise) from horizontal. The crank, coupler and
rocker angles are measured counter-clockwise from the ground line A->D (the crank angle is
unwrapped by the caller; everything here is 2*pi periodic in it). Branch ``open`` takes
t3 = atan2(F, E) + acos(K/R): the rocker stays on the left of A->D (above it for a horizontal
ground with D right of A); ``crossed`` is the mirror circuit. E lies on the rocker line
``board_extension`` beyond C. The board angle is the rocker angle minus the configured neutral
rocker angle (+ = flexion = counter-clockwise rocker rotation).
"""

import cmath
import math
from typing import NamedTuple

import numpy as np

from ._kernels import ARRAY, SCALAR
from .config import ConfigError

TWO_PI = 2.0 * math.pi
STROKES = ('forward', 'return')
_DEAD_CENTRE_SLOPE = 1e-7  # |d rocker/dq| below this: the board cannot set the crank motion


def grashof_class(crank, coupler, rocker, ground, tolerance=1e-9):
    """Grashof classification of the four-bar with the ground fixed and the crank as input.

    Returns
    -------
    str
        'crank-rocker', 'rocker-crank', 'double-crank', 'double-rocker' (Grashof),
        'change-point' (s + l = p + q within ``tolerance`` relative) or 'triple-rocker'
        (non-Grashof).

    Raises
    ------
    ConfigError
        A non-positive length, or a longest link >= the sum of the others (cannot close).
    """
    named = {'crank': crank, 'coupler': coupler, 'rocker': rocker, 'ground': ground}
    for name, length in named.items():
        if not (isinstance(length, (int, float)) and math.isfinite(length) and length > 0.0):
            raise ConfigError(f'link {name} must have a positive finite length (got {length!r})')
    total = sum(named.values())
    longest_name = max(named, key=named.get)
    longest = named[longest_name]
    if longest >= total - longest:
        raise ConfigError(
            f'linkage cannot close: {longest_name} ({longest:.4g} m) is not shorter than the sum '
            f'of the other three links ({total - longest:.4g} m)')
    shortest = min(named.values())
    others = total - shortest - longest
    if abs(shortest + longest - others) <= tolerance * longest:
        return 'change-point'
    if shortest + longest > others:
        return 'triple-rocker'
    for name, kind in (('ground', 'double-crank'), ('crank', 'crank-rocker'),
                       ('rocker', 'rocker-crank'), ('coupler', 'double-rocker')):
        if named[name] == shortest:
            return kind
    raise AssertionError('unreachable')


CHANGE_POINT_MARGIN = 0.02       # warn when (p + q) - (s + l) < this fraction of l
TRANSMISSION_MARGIN_DEG = 20.0   # warn when the transmission angle comes this close to 0 / 180


def change_point_margin(crank, coupler, rocker, ground):
    """Grashof margin ((p + q) - (s + l)) / l (dimensionless): 0 at a change point (the links
    can line up and the branch is lost), negative for a non-Grashof linkage."""
    s_, p_, q_, l_ = sorted((crank, coupler, rocker, ground))
    return ((p_ + q_) - (s_ + l_)) / l_


def transmission_extremes(crank, coupler, rocker, ground):
    """(min, max) transmission angle of a crank-rocker, rad: at crank angles 0 and pi
    (diagonal BD = ground -+ crank), closed form."""
    def angle(diagonal):
        return math.acos(max(-1.0, min(1.0, (coupler ** 2 + rocker ** 2 - diagonal ** 2)
                                       / (2.0 * coupler * rocker))))
    first, second = angle(ground - crank), angle(ground + crank)
    return min(first, second), max(first, second)


def design_warnings(crank, coupler, rocker, ground):
    """Warnings (list of str) for a closing crank-rocker that passes within
    :data:`CHANGE_POINT_MARGIN` of a change point or whose transmission angle comes within
    :data:`TRANSMISSION_MARGIN_DEG` of 0 or 180 deg (the rocker then barely responds to the
    crank and joint forces grow as 1 / sin(transmission angle))."""
    found = []
    margin = change_point_margin(crank, coupler, rocker, ground)
    if margin < CHANGE_POINT_MARGIN:
        found.append(f'the design passes within {margin * 100:.3g} % of a change point ((p + q) '
                     f'- (s + l) over the longest link; warning below '
                     f'{CHANGE_POINT_MARGIN * 100:g} %): coupler and rocker nearly line up')
    low, high = (math.degrees(v) for v in transmission_extremes(crank, coupler, rocker, ground))
    if low < TRANSMISSION_MARGIN_DEG or high > 180.0 - TRANSMISSION_MARGIN_DEG:
        found.append(f'transmission angle {low:.1f} .. {high:.1f} deg comes within '
                     f'{TRANSMISSION_MARGIN_DEG:g} deg of 0 or 180 deg: poor force transmission')
    return found


class Pose(NamedTuple):
    """Linkage position at one crank angle (angles rad from the ground line, points m in the
    frame at A)."""

    crank_angle: float
    coupler_angle: float
    rocker_angle: float
    B: np.ndarray
    C: np.ndarray
    E: np.ndarray


def _rotating_point(pivot, radius, angle, rate, accel, jerk):
    """Position, velocity, acceleration, jerk (complex, m...) of a point at ``radius`` from
    ``pivot`` on a body at ``angle`` with angular rate, acceleration and jerk."""
    direction = cmath.exp(1j * angle)
    return (pivot + radius * direction,
            radius * 1j * rate * direction,
            radius * (1j * accel - rate * rate) * direction,
            radius * (1j * (jerk - rate ** 3) - 3.0 * rate * accel) * direction)


def _xy(z):
    return np.array([z.real, z.imag])


class Linkage:
    """Kinematics of one crank-rocker design.

    Parameters
    ----------
    config : LinkageConfig

    Raises
    ------
    ConfigError
        The linkage cannot close, or is not a crank-rocker (the crank must turn fully).

    Attributes
    ----------
    warnings : list of str
        :func:`design_warnings` of the design (near a change point, transmission angle near
        0 / 180 deg); reported by ``swingboard-analyze`` on stderr.
    """

    def __init__(self, config):
        kind = grashof_class(config.crank, config.coupler, config.rocker, config.ground)
        if kind != 'crank-rocker':
            raise ConfigError(f'the bed needs a crank-rocker (crank AB turning fully); '
                              f'these lengths make a {kind}')
        self.config = config
        self.grashof_class = kind
        self.sign = 1.0 if config.assembly == 'open' else -1.0
        self.geometry = (config.crank, config.coupler, config.rocker, config.ground, self.sign)
        self._frame = cmath.exp(1j * config.ground_angle)
        self._dead_centres()
        neutral = config.board_neutral_rocker_angle
        self.neutral_rocker_angle = (0.5 * (self.rocker_min + self.rocker_max)
                                     if neutral is None else neutral)
        self.warnings = design_warnings(config.crank, config.coupler, config.rocker,
                                        config.ground)

    # -- position -------------------------------------------------------------------------
    def _angles(self, crank_angle):
        if not math.isfinite(crank_angle):
            raise ValueError(f'crank angle must be finite (got {crank_angle!r})')
        try:
            return SCALAR[0](crank_angle, self.geometry)
        except (ValueError, ZeroDivisionError):
            raise ValueError(f'linkage cannot close at crank angle {crank_angle!r} rad') from None

    def solve(self, crank_angle):
        """Pose at ``crank_angle`` (rad); ``ValueError`` if it cannot close there."""
        coupler_angle, rocker_angle = self._angles(crank_angle)
        a, _, c, d, _ = self.geometry
        frame = self._frame
        b_point = a * cmath.exp(1j * crank_angle)
        c_point = d + c * cmath.exp(1j * rocker_angle)
        e_point = d + (c + self.config.board_extension) * cmath.exp(1j * rocker_angle)
        return Pose(crank_angle, coupler_angle, rocker_angle, _xy(frame * b_point),
                    _xy(frame * c_point), _xy(frame * e_point))

    def rocker_angle(self, crank_angle):
        """Rocker angle (rad, from the ground line) at ``crank_angle``."""
        return self._angles(crank_angle)[1]

    def board_angle(self, crank_angle):
        """Board angle (rad) from its neutral, + = flexion (counter-clockwise rocker)."""
        return self._angles(crank_angle)[1] - self.neutral_rocker_angle

    def transmission_angle(self, crank_angle):
        """Transmission angle at C between coupler and rocker (rad, 0..pi; paper eq. 6)."""
        a, b, c, d, _ = self.geometry
        diagonal_sq = a * a + d * d - 2.0 * a * d * math.cos(crank_angle)
        return math.acos(max(-1.0, min(1.0, (b * b + c * c - diagonal_sq) / (2.0 * b * c))))

    # -- derivatives ----------------------------------------------------------------------
    def angle_derivatives(self, crank_angle):
        """(d t2/dq, d t3/dq, d2 t2/dq2, d2 t3/dq2, d3 t2/dq3, d3 t3/dq3) at ``crank_angle``."""
        coupler_angle, rocker_angle = self._angles(crank_angle)
        a, b, c, _, _ = self.geometry
        return SCALAR[1](crank_angle, coupler_angle, rocker_angle, a, b, c)

    def rocker_derivatives(self, crank_angle):
        """(d rocker/dq, d2 rocker/dq2, d3 rocker/dq3) at ``crank_angle`` (dimensionless, 1/rad,
        1/rad^2)."""
        derivatives = self.angle_derivatives(crank_angle)
        return derivatives[1], derivatives[3], derivatives[5]

    def coupler_derivatives(self, crank_angle):
        """(d coupler/dq, d2 coupler/dq2, d3 coupler/dq3) at ``crank_angle``."""
        derivatives = self.angle_derivatives(crank_angle)
        return derivatives[0], derivatives[2], derivatives[4]

    def point_motion(self, point, crank_angle, crank_velocity=0.0, crank_acceleration=0.0,
                     crank_jerk=0.0):
        """Position, velocity, acceleration and jerk (np.ndarray (x, y), frame at A) of joint
        'B', 'C' or the board point 'E' for the crank motion (q, qd, qdd, qddd)."""
        q, qd, qdd, qddd = crank_angle, crank_velocity, crank_acceleration, crank_jerk
        a, _, c, d, _ = self.geometry
        if point == 'B':
            pivot, radius, angle = 0.0, a, q
            rate, accel, jerk = qd, qdd, qddd
        elif point in ('C', 'E'):
            _, v1, _, v2, _, v3 = self.angle_derivatives(q)
            pivot, angle = d, self._angles(q)[1]
            radius = c if point == 'C' else c + self.config.board_extension
            rate = v1 * qd
            accel = v2 * qd * qd + v1 * qdd
            jerk = v3 * qd ** 3 + 3.0 * v2 * qd * qdd + v1 * qddd
        else:
            raise ValueError(f"point must be 'B', 'C' or 'E' (got {point!r})")
        return tuple(_xy(self._frame * z)
                     for z in _rotating_point(pivot, radius, angle, rate, accel, jerk))

    def board_point_motion(self, crank_angle, crank_velocity, crank_acceleration):
        """(position, velocity, acceleration) of the board point E, m, m/s, m/s^2."""
        return self.point_motion('E', crank_angle, crank_velocity, crank_acceleration)[:3]

    def board_point_jerk(self, crank_angle, crank_velocity, crank_acceleration, crank_jerk):
        """Jerk of the board point E, m/s^3."""
        return self.point_motion('E', crank_angle, crank_velocity, crank_acceleration,
                                 crank_jerk)[3]

    # -- dead centres, strokes ----------------------------------------------------------------
    def _dead_centres(self):
        """Rocker limits: crank and coupler collinear, extended (|AC| = b + a) and folded
        (|AC| = b - a)."""
        a, b, c, d, sign = self.geometry
        limits = []
        for length, crank_offset in ((b + a, 0.0), (b - a, math.pi)):
            rocker = sign * math.acos((length ** 2 - d * d - c * c) / (2.0 * d * c))
            c_point = d + c * cmath.exp(1j * rocker)
            crank = (cmath.phase(c_point) + crank_offset) % TWO_PI
            limits.append((rocker, crank))
        (r_low, q_low), (r_high, q_high) = sorted(limits)
        self.rocker_min, self.rocker_max = r_low, r_high
        self._dead_crank = (q_low, q_high)
        self.forward_stroke_angle = (q_high - q_low) % TWO_PI
        self.return_stroke_angle = TWO_PI - self.forward_stroke_angle

    def board_angle_limits(self):
        """(min, max) board angle, rad: the two dead centres."""
        return (self.rocker_min - self.neutral_rocker_angle,
                self.rocker_max - self.neutral_rocker_angle)

    def dead_centre_crank_angles(self):
        """(crank angle at the minimum board angle, at the maximum), rad in [0, 2*pi)."""
        return self._dead_crank

    @property
    def rocker_swing(self):
        """Rocker (board) swing between the dead centres, rad."""
        return self.rocker_max - self.rocker_min

    @property
    def time_ratio(self):
        """Forward-stroke crank angle over return-stroke crank angle (at constant crank speed:
        return time over forward time inverted; forward = board angle increasing)."""
        return self.forward_stroke_angle / self.return_stroke_angle

    def stroke_of(self, crank_angle):
        """'forward' (board angle increasing with the crank) or 'return' at ``crank_angle``."""
        offset = (crank_angle - self._dead_crank[0]) % TWO_PI
        return 'forward' if offset <= self.forward_stroke_angle else 'return'

    # -- board-space inverse kinematics ---------------------------------------------------
    def crank_angle_for_board_angle(self, board_angle, stroke):
        """Crank angle (rad) putting the board at ``board_angle`` on the given stroke.

        The forward stroke is the crank arc from the minimum-board dead centre counter-clockwise
        to the maximum one (the result lies in that arc, starting at the crank angle of the
        minimum dead centre); ``return`` the rest of the turn.

        Raises
        ------
        ValueError
            Unknown stroke, or a board angle outside :meth:`board_angle_limits`.
        """
        if stroke not in STROKES:
            raise ValueError(f"stroke must be 'forward' or 'return' (got {stroke!r})")
        low, high = self.board_angle_limits()
        span = high - low
        if not (math.isfinite(board_angle)
                and low - 1e-12 * span <= board_angle <= high + 1e-12 * span):
            raise ValueError(f'board angle {board_angle!r} rad is outside the reach of the '
                             f'linkage [{low:.6f}, {high:.6f}] rad')
        rocker = min(max(board_angle + self.neutral_rocker_angle, self.rocker_min), self.rocker_max)
        q_start, q_stop = self._dead_crank
        forward = stroke == 'forward'
        # at a dead centre return its exact crank angle (the circle intersection is ill-conditioned)
        if abs(rocker - self.rocker_min) <= 1e-12 * span:
            return q_start if forward else q_stop + self.return_stroke_angle
        if abs(rocker - self.rocker_max) <= 1e-12 * span:
            return q_start + self.forward_stroke_angle if forward else q_stop
        a, b, c, d, _ = self.geometry
        c_point = d + c * cmath.exp(1j * rocker)
        radius = abs(c_point)
        cos_arg = max(-1.0, min(1.0, (a * a + radius * radius - b * b) / (2.0 * a * radius)))
        base, half = cmath.phase(c_point), math.acos(cos_arg)
        start = q_start if forward else q_stop
        length = self.forward_stroke_angle if forward else self.return_stroke_angle
        candidates = [start + (q - start) % TWO_PI for q in (base + half, base - half)]
        inside = [q for q in candidates if q - start <= length + 1e-9]
        # exactly one candidate lies in the stroke arc (both coincide at a dead centre)
        return min(inside or candidates, key=lambda q: q - start)

    def crank_motion_for_board_motion(self, board_angle, board_velocity, board_acceleration,
                                      stroke):
        """Crank (angle, velocity, acceleration) for a board (angle, rate, acceleration).

        qd = bd / t3', qdd = (bdd - t3'' qd^2) / t3'. Raises ``ValueError`` at a dead centre
        (t3' = 0), where board motion does not determine the crank motion.
        """
        q = self.crank_angle_for_board_angle(board_angle, stroke)
        v1, v2, _ = self.rocker_derivatives(q)
        if abs(v1) < _DEAD_CENTRE_SLOPE:
            raise ValueError('board angle is at a dead centre: the crank motion is not '
                             'determined by the board motion there')
        qd = board_velocity / v1
        return q, qd, (board_acceleration - v2 * qd * qd) / v1

    # -- arrays (whole-cycle analysis) ------------------------------------------------------
    def cycle(self, crank_angles):
        """Vectorised kinematics over an array of crank angles.

        Returns
        -------
        dict
            'q', 'coupler_angle', 'rocker_angle', derivative arrays 'u1', 'v1', 'u2', 'v2', 'u3',
            'v3' (coupler u / rocker v, k-th derivative w.r.t. q), 'B', 'C', 'E' complex arrays
            (x + i y, m, frame at A), 'transmission_angle' (rad).
        """
        q = np.asarray(crank_angles, dtype=float)
        with np.errstate(invalid='ignore'):
            coupler_angle, rocker_angle = ARRAY[0](q, self.geometry)
        if not np.all(np.isfinite(rocker_angle)):
            raise ValueError('linkage cannot close at some crank angles')
        a, b, c, d, _ = self.geometry
        u1, v1, u2, v2, u3, v3 = ARRAY[1](q, coupler_angle, rocker_angle, a, b, c)
        rocker_dir = np.exp(1j * rocker_angle)
        diagonal_sq = a * a + d * d - 2.0 * a * d * np.cos(q)
        return {
            'q': q, 'coupler_angle': coupler_angle, 'rocker_angle': rocker_angle,
            'u1': u1, 'v1': v1, 'u2': u2, 'v2': v2, 'u3': u3, 'v3': v3,
            'B': self._frame * a * np.exp(1j * q),
            'C': self._frame * (d + c * rocker_dir),
            'E': self._frame * (d + (c + self.config.board_extension) * rocker_dir),
            'transmission_angle': np.arccos(np.clip(
                (b * b + c * c - diagonal_sq) / (2.0 * b * c), -1.0, 1.0)),
        }
