"""The linkage formulas, written once and instantiated three ways.

:func:`make_kernels` closes the formulas over a set of elementary functions: Python's ``math``
(scalar hot path: the controller's feed-forward), ``numpy`` (whole-cycle analysis on arrays)
and, compiled by numba, the long-simulation kernel (see :mod:`.simulate`). The formulas therefore
use no branches on values; crank_terms and potential call only rocker_direction.

All angles here are in the GROUND frame: x' along A->D, y' to its left; the crank angle q, the
coupler angle t2 and the rocker angle t3 are measured counter-clockwise from A->D.

The parameter tuple ``p`` (built by :func:`parameter_tuple`) holds, in order:
a, b, c, d (crank, coupler, rocker, ground lengths, m), sign (+1 open, -1 crossed branch),
sin and cos of the ground inclination, g (m/s^2), J_A (crank about A plus rotor and reducer
reflected, kg m^2), M1x, M1y (crank first moment of mass in the crank frame, kg m),
m2, s2x, s2y, I2 (coupler mass, centre of mass in the coupler frame, inertia about it),
J_D, M3x, M3y, m3 (everything carried by the rocker: inertia about D, first moments in the rocker
frame, total mass), cA..cD (joint viscous damping, N m s/rad), TA..TD (joint Coulomb friction,
N m), eps (rad/s, smoothing of the Coulomb sign), b_drive (N m s/rad), T_drive (N m) (drive
train friction at the crank), k (N m/rad), t0 (rad) (spring at D).
"""

import math

import numpy as np

PARAMETER_NAMES = ('a', 'b', 'c', 'd', 'sign', 'sin_ground', 'cos_ground', 'g', 'J_A', 'M1x',
                   'M1y', 'm2', 's2x', 's2y', 'I2', 'J_D', 'M3x', 'M3y', 'm3', 'cA', 'cB', 'cC',
                   'cD', 'TA', 'TB', 'TC', 'TD', 'eps', 'b_drive', 'T_drive', 'k_spring',
                   'spring_free_angle')
INDEX = {name: i for i, name in enumerate(PARAMETER_NAMES)}
EPS, B_DRIVE, T_DRIVE = INDEX['eps'], INDEX['b_drive'], INDEX['T_drive']
M3X, M3Y, SPRING_FREE_ANGLE = INDEX['M3x'], INDEX['M3y'], INDEX['spring_free_angle']


def make_kernels(sin, cos, atan2, sqrt):
    """Return (rocker_angles, angle_derivatives, crank_terms, potential, rocker_direction)
    closed over the given elementary functions (scalar ``math`` or array ``numpy`` versions)."""

    def rocker_direction(cq, sq, a, b, c, d, sign):
        """(cos t3, sin t3, t3) of the Freudenstein solution without evaluating atan2 + acos and
        then cos/sin of their sum: with cos(phi), sin(phi) = (E, F)/R and cos(psi) = K/R,
        t3 = phi + sign*psi by the angle-sum identities (one atan2 left, for t3 itself; in a
        crank-rocker t3 stays inside (-pi, pi) on either branch)."""
        e_coef = 2.0 * c * (d - a * cq)
        f_coef = -2.0 * a * c * sq
        k_coef = b * b - a * a - c * c - d * d + 2.0 * a * d * cq
        radius = sqrt(e_coef * e_coef + f_coef * f_coef)
        cos_psi = k_coef / radius
        # 1 - cos^2 is clipped at 0 without a branch (0.5 (x + |x|) = max(x, 0)): near a change
        # point rounding can push |cos_psi| a few ulp above 1, which would be a silent NaN
        one_minus = 1.0 - cos_psi * cos_psi
        sin_psi = sign * sqrt(0.5 * (one_minus + abs(one_minus)))
        cos_phi, sin_phi = e_coef / radius, f_coef / radius
        c3 = cos_phi * cos_psi - sin_phi * sin_psi
        s3 = sin_phi * cos_psi + cos_phi * sin_psi
        return c3, s3, atan2(s3, c3)

    def rocker_angles(q, p):
        """(coupler angle t2 - unwrapped against t3 -, rocker angle t3) at crank angle q.

        Freudenstein: E cos t3 + F sin t3 = K with the lengths of eq. 5 written out:
        E = 2c(d - a cos q), F = -2ac sin q, K = b^2 - a^2 - c^2 - d^2 + 2ad cos q,
        t3 = atan2(F, E) + sign * acos(K / sqrt(E^2 + F^2)).
        """
        a, b, c, d, sign = p[0], p[1], p[2], p[3], p[4]
        cq, sq = cos(q), sin(q)
        c3, s3, t3 = rocker_direction(cq, sq, a, b, c, d, sign)
        t2_raw = atan2(c * s3 - a * sq, d + c * c3 - a * cq)
        # t2 - t3 never crosses 0 or pi in a crank-rocker: keep t2 continuous relative to t3.
        relative = atan2(sin(t2_raw - t3), cos(t2_raw - t3))
        return t3 + relative, t3

    def angle_derivatives(q, t2, t3, a, b, c):
        """First, second and third derivatives of t2 and t3 with respect to q.

        Differentiating the loop a e^{iq} + b e^{i t2} - c e^{i t3} = d k times gives
        i b t2^(k) e^{i t2} - i c t3^(k) e^{i t3} + R_k = 0, solved in closed form:
        t2^(k) = Re(R_k e^{-i t3}) / (b sin(t2 - t3)), t3^(k) = Re(R_k e^{-i t2}) / (c sin(t2 - t3)).
        """
        cq, sq, c2, s2, c3, s3 = cos(q), sin(q), cos(t2), sin(t2), cos(t3), sin(t3)
        s23 = sin(t2 - t3)
        rr, ri = -a * sq, a * cq
        u1 = (rr * c3 + ri * s3) / (b * s23)
        v1 = (rr * c2 + ri * s2) / (c * s23)
        rr = -a * cq - b * u1 * u1 * c2 + c * v1 * v1 * c3
        ri = -a * sq - b * u1 * u1 * s2 + c * v1 * v1 * s3
        u2 = (rr * c3 + ri * s3) / (b * s23)
        v2 = (rr * c2 + ri * s2) / (c * s23)
        rr = (a * sq - 3.0 * b * u1 * u2 * c2 + b * u1 ** 3 * s2
              + 3.0 * c * v1 * v2 * c3 - c * v1 ** 3 * s3)
        ri = (-a * cq - 3.0 * b * u1 * u2 * s2 - b * u1 ** 3 * c2
              + 3.0 * c * v1 * v2 * s3 + c * v1 ** 3 * c3)
        u3 = (rr * c3 + ri * s3) / (b * s23)
        v3 = (rr * c2 + ri * s2) / (c * s23)
        return u1, v1, u2, v2, u3, v3

    def crank_terms(q, p):
        """Reduced 1-DOF model terms at crank angle q.

        Returns (I_eq, dI_eq/dq, G, c_eq, T_joint_coulomb, spring torque, t3) where
        inverse dynamics is tau = I_eq qdd + 1/2 I_eq' qd^2 + G + c_eq qd + spring
        + b_drive qd + (T_joint_coulomb + T_drive) sgn(qd). Calls only rocker_direction (numba
        compiles both).
        """
        (a, b, c, d, sign, sin_g, cos_g, g, j_a, m1x, m1y, m2, s2x, s2y, i2, j_d, m3x, m3y,
         m3, c_a, c_b, c_c, c_d, t_a, t_b, t_c, t_d, eps, b_drive, t_drive, k_spring,
         free_angle) = p
        cq, sq = cos(q), sin(q)
        c3, s3, t3 = rocker_direction(cq, sq, a, b, c, d, sign)
        dx = d + c * c3 - a * cq
        dy = c * s3 - a * sq
        inv_len = 1.0 / b  # |C - B| = b on closure
        c2, s2 = dx * inv_len, dy * inv_len
        s23 = s2 * c3 - c2 * s3
        u1 = (-a * sq * c3 + a * cq * s3) / (b * s23)
        v1 = (-a * sq * c2 + a * cq * s2) / (c * s23)
        rr = -a * cq - b * u1 * u1 * c2 + c * v1 * v1 * c3
        ri = -a * sq - b * u1 * u1 * s2 + c * v1 * v1 * s3
        u2 = (rr * c3 + ri * s3) / (b * s23)
        v2 = (rr * c2 + ri * s2) / (c * s23)
        # coupler centre of mass G2 = B + R(t2) s2: its first and second q-derivatives
        wx = s2x * c2 - s2y * s2
        wy = s2x * s2 + s2y * c2
        gx = -a * sq - u1 * wy
        gy = a * cq + u1 * wx
        hx = -a * cq - u2 * wy - u1 * u1 * wx
        hy = -a * sq + u2 * wx - u1 * u1 * wy
        inertia = j_a + m2 * (gx * gx + gy * gy) + i2 * u1 * u1 + j_d * v1 * v1
        d_inertia = 2.0 * (m2 * (gx * hx + gy * hy) + i2 * u1 * u2 + j_d * v1 * v2)
        # gravity torque dV/dq; world height of a ground-frame vector (x, y) is sin_g x + cos_g y
        crank_x = -(m1x * sq + m1y * cq)
        crank_y = m1x * cq - m1y * sq
        rocker_x = -(m3x * s3 + m3y * c3)
        rocker_y = m3x * c3 - m3y * s3
        gravity = g * (sin_g * (crank_x + m2 * gx + v1 * rocker_x)
                       + cos_g * (crank_y + m2 * gy + v1 * rocker_y))
        damping = (c_a + c_b * (u1 - 1.0) ** 2 + c_c * (v1 - u1) ** 2 + c_d * v1 * v1)
        coulomb = t_a + t_b * abs(u1 - 1.0) + t_c * abs(v1 - u1) + t_d * abs(v1)
        spring = k_spring * (t3 - free_angle) * v1
        return inertia, d_inertia, gravity, damping, coulomb, spring, t3

    def potential(q, p):
        """Potential energy (gravity + spring at D), J, zero reference at A's height."""
        (a, b, c, d, sign, sin_g, cos_g, g, j_a, m1x, m1y, m2, s2x, s2y, i2, j_d, m3x, m3y,
         m3, c_a, c_b, c_c, c_d, t_a, t_b, t_c, t_d, eps, b_drive, t_drive, k_spring,
         free_angle) = p
        cq, sq = cos(q), sin(q)
        c3, s3, t3 = rocker_direction(cq, sq, a, b, c, d, sign)
        c2, s2 = (d + c * c3 - a * cq) / b, (c * s3 - a * sq) / b
        crank = (m1x * cq - m1y * sq, m1x * sq + m1y * cq)
        coupler = (m2 * (a * cq + s2x * c2 - s2y * s2), m2 * (a * sq + s2x * s2 + s2y * c2))
        rocker = (m3 * d + m3x * c3 - m3y * s3, m3x * s3 + m3y * c3)
        x = crank[0] + coupler[0] + rocker[0]
        y = crank[1] + coupler[1] + rocker[1]
        return g * (sin_g * x + cos_g * y) + 0.5 * k_spring * (t3 - free_angle) ** 2

    return rocker_angles, angle_derivatives, crank_terms, potential, rocker_direction


SCALAR = make_kernels(math.sin, math.cos, math.atan2, math.sqrt)
ARRAY = make_kernels(np.sin, np.cos, np.arctan2, np.sqrt)
