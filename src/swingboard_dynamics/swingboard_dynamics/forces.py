"""Joint forces by an independent Newton-Euler solve of the three links, and rod stresses.

Each link is a rigid body (the rocker carries the board, the patient load and any
counterweight). Forces are in the frame at A (x horizontal, y up), written as complex numbers
x + i y; the planar cross product a x b = Im(conj(a) b). Joint force conventions:

- F_A: ground on crank at A;   F_B: crank on coupler at B (crank feels -F_B);
- F_C: coupler on rocker at C (coupler feels -F_C);   F_D: ground on rocker at D.

Joint friction acts as moments on the joined bodies: viscous c_j * relative rate, Coulomb
T_j * sign(relative rate / qd) * tanh(qd / eps) (the reduced model's smoothing, so both models
describe the same machine). The motor side supplies tau; the reducer shaft delivers
tau - drive friction - reflected rotor inertia * qdd to the crank.

Stresses: each rod is a beam along its pin line; at its critical sections (every point where a
load enters and the ends) the internal force and moment give axial stress N/A and bending stress
M c / I; the crank's drive shaft (taken with the crank rod's section and material: an
assumption, documented in docs/dynamics.md) carries the shaft torque in torsion. Von Mises
sqrt(sigma^2 + 3 tau^2); safety factor = yield strength / peak von Mises over the motion.
"""

import math
from typing import NamedTuple

import numpy as np

from ._kernels import B_DRIVE, EPS, SPRING_FREE_ANGLE, T_DRIVE
from .dynamics import rocker_bodies

GRAVITY_DIRECTION = -1j


def _cross(a, b):
    return (np.conj(a) * b).imag


class JointForces(NamedTuple):
    """Newton-Euler result over arrays of crank motion: joint forces (complex N, frame at A),
    the crank torque tau (N m, motor side, as the reduced model's total), and the per-link
    loads needed for stresses."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    crank_torque: np.ndarray
    shaft_torque: np.ndarray
    links: dict


class _Body(NamedTuple):
    mass: float
    position: np.ndarray   # complex, world
    acceleration: np.ndarray
    inertia: float          # about its centre of mass
    along: float            # position along the link's pin line from the link origin, m


def _rigid_point(origin, origin_accel, direction, rate, accel, along, perp):
    """World position and acceleration of a point (along, perp) of a rotating link."""
    offset = direction * (along + 1j * perp)
    return origin + offset, origin_accel + (1j * accel - rate * rate) * offset


def joint_forces(dynamics, crank_angle, crank_velocity, crank_acceleration):
    """Newton-Euler joint forces over arrays (or scalars) of crank motion.

    Returns
    -------
    JointForces
    """
    q = np.atleast_1d(np.asarray(crank_angle, dtype=float))
    qd = np.broadcast_to(np.asarray(crank_velocity, dtype=float), q.shape)
    qdd = np.broadcast_to(np.asarray(crank_acceleration, dtype=float), q.shape)
    config, linkage, p = dynamics.config, dynamics.linkage, dynamics.parameters
    cycle = linkage.cycle(q)
    ground = np.exp(1j * config.ground_angle)
    g = config.gravity * GRAVITY_DIRECTION
    u1, v1, u2, v2 = cycle['u1'], cycle['v1'], cycle['u2'], cycle['v2']
    rates = (qd, u1 * qd, v1 * qd)
    accels = (qdd, u2 * qd * qd + u1 * qdd, v2 * qd * qd + v1 * qdd)
    directions = (ground * np.exp(1j * q), ground * np.exp(1j * cycle['coupler_angle']),
                  ground * np.exp(1j * cycle['rocker_angle']))
    a_point, b_point, c_point = 0.0, cycle['B'], cycle['C']
    d_point = ground * config.ground
    b_accel = (1j * qdd - qd * qd) * b_point

    # bodies of each link
    m1, s1, i1 = config.links['crank'].mass_properties(config.crank)
    m2, s2, i2 = config.links['coupler'].mass_properties(config.coupler)
    crank_bodies = [_Body(m1, *_rigid_point(a_point, 0.0, directions[0], rates[0], accels[0], *s1),
                          i1, s1[0])]
    coupler_bodies = [_Body(m2, *_rigid_point(b_point, b_accel, directions[1], rates[1], accels[1],
                                              *s2), i2, s2[0])]
    rocker_list = [_Body(mass, *_rigid_point(d_point, 0.0, directions[2], rates[2], accels[2],
                                             along, perp), inertia, along)
                   for mass, (along, perp), inertia in rocker_bodies(config, dynamics.load)]

    # joint friction moments (moment on the body named second in each pair)
    smooth = np.tanh(qd / p[EPS])
    relative = {'A': np.ones_like(q), 'B': u1 - 1.0, 'C': v1 - u1, 'D': v1}
    moment = {j: -(config.damping[j] * relative[j] * qd
                   + config.coulomb[j] * np.sign(relative[j]) * smooth) for j in 'ABCD'}
    free = p[SPRING_FREE_ANGLE]
    spring_moment = -config.spring.stiffness * (cycle['rocker_angle'] - free)

    def resultant(bodies, about, angular_accel):
        """Sum over bodies of m (a - g) and of the moment I alpha + r x m (a - g) about a point."""
        force = sum(b.mass * (b.acceleration - g) for b in bodies)
        torque = sum(b.inertia * angular_accel + _cross(b.position - about,
                                                         b.mass * (b.acceleration - g))
                     for b in bodies)
        return force, torque

    coupler_force, coupler_moment_b = resultant(coupler_bodies, b_point, accels[1])
    rocker_force, rocker_moment_d = resultant(rocker_list, d_point, accels[2])
    # unknown F_C from the coupler's moment about B and the rocker's moment about D:
    # coupler: (C - B) x (-F_C) + M_B - M_C = coupler_moment_b
    # rocker:  (C - D) x F_C + M_C + M_D + M_spring = rocker_moment_d
    r1, r2 = c_point - b_point, c_point - d_point
    rhs1 = moment['B'] - moment['C'] - coupler_moment_b   # = (C - B) x F_C
    rhs2 = rocker_moment_d - moment['C'] - moment['D'] - spring_moment   # = (C - D) x F_C
    det = r1.real * r2.imag - r1.imag * r2.real
    # solve [ -r1y  r1x ; -r2y  r2x ] [Fx; Fy] = [rhs1; rhs2]
    fx = (rhs1 * r2.real - rhs2 * r1.real) / det
    fy = (r2.imag * rhs1 - r1.imag * rhs2) / det
    f_c = fx + 1j * fy
    f_b = f_c + coupler_force
    f_d = rocker_force - f_c
    crank_force, crank_moment_a = resultant(crank_bodies, a_point, accels[0])
    f_a = f_b + crank_force
    # crank about A: shaft + M_A - M_B + (B - A) x (-F_B) = crank_moment_a
    shaft = crank_moment_a - moment['A'] + moment['B'] + _cross(b_point, f_b)
    drive = p[B_DRIVE] * qd + p[T_DRIVE] * smooth
    tau = shaft + drive + dynamics.reflected_inertia * qdd
    links = {
        'crank': (a_point, directions[0], config.crank,
                  crank_bodies, [(config.crank, -f_b, -moment['B'])], accels[0]),
        'coupler': (b_point, directions[1], config.coupler,
                    coupler_bodies, [(config.coupler, -f_c, -moment['C'])], accels[1]),
        'rocker': (d_point, directions[2], config.rocker + config.board_extension,
                   rocker_list, [(config.rocker, f_c, moment['C'])], accels[2]),
    }
    return JointForces(f_a, f_b, f_c, f_d, tau, shaft, links)


class LinkStress(NamedTuple):
    """Peak stresses of one link over the motion and all its critical sections (Pa), the
    section where the combined (von Mises) stress peaks, and the safety factor."""

    material: str
    yield_strength: float
    axial: float
    bending: float
    torsion: float
    von_mises: float
    safety_factor: float
    critical_section: float  # m from the link origin (A, B or D) where von Mises peaks


def _section_loads(origin, direction, bodies, point_loads, angular_accel, station):
    """Internal axial force and bending moment at ``station`` (m from the origin): the loads on
    the outer part (station..length) balanced by the inner part."""
    point = origin + direction * station
    force = 0.0
    torque = 0.0
    for body in bodies:
        if body.along > station:
            inertial = body.mass * body.acceleration  # acceleration here already minus g
            force = force + inertial
            torque = torque + body.inertia * angular_accel + _cross(body.position - point, inertial)
    for along, applied, applied_moment in point_loads:
        if along > station:
            at = origin + direction * along
            force = force - applied
            torque = torque - applied_moment - _cross(at - point, applied)
    return force, torque


def link_stresses(dynamics, forces):
    """Peak axial, bending, torsion and von Mises stress of each link (and the crank shaft)
    over the motion of ``forces`` (a :class:`JointForces`). Returns {name: LinkStress}."""
    config = dynamics.config
    g = config.gravity * GRAVITY_DIRECTION
    result = {}
    for name, (origin, direction, length, bodies, point_loads, angular_accel) in forces.links.items():
        body = config.links[name]
        # the loads' m(a - g) form: gravity is part of each body's inertial term
        gravity_bodies = [b._replace(acceleration=b.acceleration - g) for b in bodies]
        stations = sorted({0.0, length * (1 - 1e-9)} | {b.along * (1 - 1e-9) for b in bodies
                                                         if 0.0 < b.along < length}
                          | {along * (1 - 1e-9) for along, _, _ in point_loads if along < length})
        von_mises, axial_peak, bending_peak, critical = 0.0, 0.0, 0.0, 0.0
        for station in stations:
            force, torque = _section_loads(origin, direction, gravity_bodies, point_loads,
                                           angular_accel, station)
            axial = np.abs((force * np.conj(direction)).real) / body.area
            bending = np.abs(torque) * (body.diameter / 2.0) / body.second_moment
            normal = float(np.max(axial + bending))  # outer fibre; no torsion in a planar rod
            axial_peak = max(axial_peak, float(axial.max()))
            bending_peak = max(bending_peak, float(bending.max()))
            if normal > von_mises:
                von_mises, critical = normal, station
        result[name] = LinkStress(body.material.name, body.material.yield_strength, axial_peak,
                                  bending_peak, 0.0, von_mises,
                                  body.material.yield_strength / max(von_mises, 1e-30), critical)
    crank = config.links['crank']
    torsion = float(np.max(np.abs(forces.shaft_torque))) * (crank.diameter / 2.0) / crank.polar_moment
    von_mises = math.sqrt(3.0) * torsion
    result['crank_shaft'] = LinkStress(crank.material.name, crank.material.yield_strength, 0.0,
                                       0.0, torsion, von_mises,
                                       crank.material.yield_strength / max(von_mises, 1e-30), 0.0)
    return result
