"""Reduced Lagrangian dynamics: independent energy checks, derivatives, inverse/forward
consistency, load regressor, RK4 plant against an adaptive reference, energy conservation."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from swingboard_dynamics import (Linkage, LinkageDynamics, PatientLoad, Plant, config_from_dict,
                                 default_config)
from swingboard_dynamics.config import deep_merge

ANGLES = np.linspace(-3.5, 9.0, 41)


def variant(*overrides, **mass_model):
    """The default design with parts of the mass model replaced (mappings merged in order)."""
    base = {'links': {'crank': 0.122, 'coupler': 0.326, 'rocker': 0.285, 'ground': 0.375,
                      'board_extension': 0.2}}
    for override in overrides + (mass_model,):
        base = deep_merge(base, {'mass_model': override})
    return config_from_dict(base)


LOSSLESS = {'damping': {'A': 0.0, 'B': 0.0, 'C': 0.0, 'D': 0.0},
            'coulomb': {'A': 0.0, 'B': 0.0, 'C': 0.0, 'D': 0.0},
            'reducer': {'viscous_friction': 0.0, 'coulomb_friction': 0.0}}


@pytest.fixture(params=['default', 'inclined-crossed-spring-cw'])
def dynamics(request):
    if request.param == 'default':
        return LinkageDynamics(default_config())
    config = config_from_dict(deep_merge(
        {'links': {'crank': 0.122, 'coupler': 0.326, 'rocker': 0.285, 'ground': 0.375,
                   'board_extension': 0.2}},
        {'ground_angle_deg': 20.0, 'assembly': 'crossed',
         'mass_model': {'spring': {'stiffness': 3.0, 'free_rocker_angle_deg': -120.0},
                        'counterweight': {'mass': 2.0, 'distance': 0.12, 'angle_deg': 160.0},
                        'load': {'offset': 0.03},
                        'links': {'coupler': {'material': 'steel_s235', 'diameter': 0.012,
                                              'centre_of_mass': [0.1, 0.01]}}}}))
    return LinkageDynamics(config)


def body_states(dynamics, q):
    """World positions of every body's centre of mass and the absolute body angles at q,
    computed from the pose only (no kinematic coefficients)."""
    config, linkage = dynamics.config, dynamics.linkage
    pose = linkage.solve(q)
    ground = config.ground_angle
    d_point = config.ground * np.array([math.cos(ground), math.sin(ground)])

    def place(origin, angle, along, perp):
        return origin + along * np.array([math.cos(angle), math.sin(angle)]) + \
            perp * np.array([-math.sin(angle), math.cos(angle)])

    bodies = []
    m1, s1, i1 = config.links['crank'].mass_properties(config.crank)
    bodies.append((m1, i1, place(np.zeros(2), q + ground, *s1), q + ground))
    m2, s2, i2 = config.links['coupler'].mass_properties(config.coupler)
    bodies.append((m2, i2, place(pose.B, pose.coupler_angle + ground, *s2),
                   pose.coupler_angle + ground))
    from swingboard_dynamics.dynamics import rocker_bodies
    for mass, (along, perp), inertia in rocker_bodies(config, dynamics.load):
        bodies.append((mass, inertia, place(d_point, pose.rocker_angle + ground, along, perp),
                       pose.rocker_angle + ground))
    return bodies, pose


def test_equivalent_inertia_equals_kinetic_energy_from_body_velocities(dynamics):
    h = 1e-6
    for q in ANGLES:
        before, _ = body_states(dynamics, q - h)
        after, _ = body_states(dynamics, q + h)
        kinetic = 0.0  # at unit crank speed
        for (m, i, p0, a0), (_, _, p1, a1) in zip(before, after):
            kinetic += 0.5 * m * np.sum(((p1 - p0) / (2 * h)) ** 2) + 0.5 * i * ((a1 - a0) / (2 * h)) ** 2
        expected = 2.0 * kinetic + dynamics.reflected_inertia
        assert dynamics.equivalent_inertia(q)[0] == pytest.approx(expected, rel=1e-7)


def test_potential_energy_from_body_heights_and_gravity_torque(dynamics):
    config = dynamics.config
    free = config.spring.free_rocker_angle
    free = dynamics.linkage.neutral_rocker_angle if free is None else free
    h = 1e-5
    for q in ANGLES:
        bodies, pose = body_states(dynamics, q)
        expected = sum(m * config.gravity * p[1] for m, _, p, _ in bodies)
        expected += 0.5 * config.spring.stiffness * (pose.rocker_angle - free) ** 2
        assert dynamics.potential_energy(q) == pytest.approx(expected, rel=1e-12, abs=1e-12)
        derivative = (dynamics.potential_energy(q + h) - dynamics.potential_energy(q - h)) / (2 * h)
        tb = dynamics.inverse_dynamics(q, 0.0, 0.0)
        assert tb.gravity + tb.spring == pytest.approx(derivative, rel=1e-7, abs=1e-8)


def test_inertia_derivative_matches_finite_difference(dynamics):
    h = 1e-5
    for q in ANGLES:
        fd = (dynamics.equivalent_inertia(q + h)[0] - dynamics.equivalent_inertia(q - h)[0]) / (2 * h)
        assert dynamics.equivalent_inertia(q)[1] == pytest.approx(fd, rel=1e-6, abs=1e-9)


def test_point_mass_on_rocker_has_the_textbook_answer():
    massless = {'material': 'aluminium_6061_t6', 'diameter': 0.01, 'mass': 0.0, 'inertia': 0.0}
    config = variant(LOSSLESS, links={'crank': massless, 'coupler': massless, 'rocker': massless},
                     board={'mass': 0.0}, load={'mass': 3.0, 'distance': 0.4, 'inertia': 0.0},
                     motor={'rotor_inertia': 0.0}, reducer={'inertia': 0.0})
    dynamics = LinkageDynamics(config)
    for q in ANGLES:
        v1 = dynamics.linkage.rocker_derivatives(q)[0]
        rocker = dynamics.linkage.rocker_angle(q)
        assert dynamics.equivalent_inertia(q)[0] == pytest.approx(3.0 * 0.16 * v1 * v1, abs=1e-14)
        assert dynamics.gravity_torque(q) == pytest.approx(3.0 * 9.80665 * 0.4 * math.cos(rocker) * v1,
                                                           abs=1e-12)


def test_reflected_rotor_inertia_is_included():
    with_rotor = LinkageDynamics(default_config())
    bare = LinkageDynamics(variant(motor={'rotor_inertia': 0.0}, reducer={'inertia': 0.0}))
    expected = (1.0e-4 + 2.0e-5) * 10.0 ** 2
    assert with_rotor.reflected_inertia == pytest.approx(expected)
    for q in ANGLES:
        assert with_rotor.equivalent_inertia(q)[0] - bare.equivalent_inertia(q)[0] == \
            pytest.approx(expected, rel=1e-12)
    # the numerical trap: the bare linkage's inertia collapses at the dead centres
    q_low, q_high = bare.linkage.dead_centre_crank_angles()
    assert bare.equivalent_inertia(q_low)[0] < 0.01 * bare.equivalent_inertia(q_low + 1.5)[0]
    assert with_rotor.crank_torque_limit == pytest.approx(3.8 * 10.0 * 0.9)


def test_forward_dynamics_inverts_inverse_dynamics(dynamics):
    for q in ANGLES:
        for qd, qdd in ((0.0, 0.0), (2.0, 0.5), (-1.3, 7.0), (0.004, -3.0)):
            tau = dynamics.inverse_dynamics(q, qd, qdd).total
            assert dynamics.forward_acceleration(q, qd, tau) == pytest.approx(qdd, abs=1e-9)
            assert dynamics.feedforward_torque(q, qd, qdd) == pytest.approx(tau, rel=1e-14, abs=1e-14)
            # an external torque acts like motor torque
            assert dynamics.forward_acceleration(q, qd, tau - 1.5, external_torque=1.5) == \
                pytest.approx(qdd, abs=1e-9)


def test_breakdown_parts_and_array_evaluation(dynamics):
    qd = np.linspace(-3.0, 3.0, ANGLES.size)
    qdd = np.linspace(5.0, -5.0, ANGLES.size)
    arrays = dynamics.inverse_dynamics(ANGLES, qd, qdd)
    for i, q in enumerate(ANGLES):
        scalar = dynamics.inverse_dynamics(q, qd[i], qdd[i])
        assert [part[i] for part in arrays] == pytest.approx(list(scalar), rel=1e-12, abs=1e-12)
        assert scalar.total == pytest.approx(sum(scalar[:6]))
        # dissipative parts oppose the motion; inertial part vanishes at rest
        assert scalar.damping * qd[i] >= 0.0 and scalar.coulomb * qd[i] >= 0.0
        assert scalar.friction * qd[i] >= 0.0
    assert dynamics.inverse_dynamics(1.0, 0.0, 0.0).inertial == 0.0


def test_energy_rate_equals_conservative_power(dynamics):
    # d/dt (1/2 I qd^2 + V) = (inertial + gravity + spring) * qd along any motion
    h = 1e-5

    def motion(t):
        return 0.4 + 1.5 * t + 2.0 * t * t, 1.5 + 4.0 * t, 4.0

    for t in (0.0, 0.5, 1.2, 2.0):
        q, qd, qdd = motion(t)
        rate = (dynamics.energy(*motion(t + h)[:2]) - dynamics.energy(*motion(t - h)[:2])) / (2 * h)
        tb = dynamics.inverse_dynamics(q, qd, qdd)
        assert rate == pytest.approx((tb.inertial + tb.gravity + tb.spring) * qd, rel=1e-6)


def test_load_regressor_reproduces_the_load_torque(dynamics):
    loads = [PatientLoad(4.5, 0.30), PatientLoad(2.0, 0.45, offset=-0.02, inertia=0.01)]
    bare = dynamics.with_load(None)
    for load in loads:
        loaded = dynamics.with_load(load)
        theta = np.array(load.parameters())
        for q in ANGLES[::4]:
            for qd, qdd in ((0.0, 0.0), (2.0, -3.0), (-1.0, 4.0)):
                phi = loaded.load_regressor(q, qd, qdd)
                difference = loaded.feedforward_torque(q, qd, qdd) - bare.feedforward_torque(q, qd, qdd)
                assert phi @ theta == pytest.approx(difference, rel=1e-10, abs=1e-12)


def test_with_load_replaces_only_the_load():
    base = LinkageDynamics(default_config())
    assert base.load == default_config().load
    heavier = base.with_load(PatientLoad(9.0, 0.40, inertia=0.02))
    assert heavier.equivalent_inertia(1.0)[0] > base.equivalent_inertia(1.0)[0]
    assert base.with_load(base.load).parameters == base.parameters
    with pytest.raises(TypeError):
        base.with_load({'mass': 1.0})


def test_plant_rk4_matches_adaptive_reference():
    dynamics = LinkageDynamics(default_config())
    torque = 0.8  # spins the crank up to ~40 rad/s: a hard case (fast dead-centre passes)
    reference = solve_ivp(lambda t, s: [s[1], dynamics.forward_acceleration(s[0], s[1], torque)],
                          (0.0, 3.0), [0.5, 0.0], method='DOP853', rtol=1e-12, atol=1e-12,
                          dense_output=True)
    errors = []
    for dt in (2e-3, 1e-3):
        plant = Plant(dynamics, crank_angle=0.5, crank_velocity=0.0)
        for _ in range(round(3.0 / dt)):
            plant.step(torque, dt)
        assert plant.time == pytest.approx(3.0)
        errors.append(abs(plant.crank_angle - reference.y[0, -1]))
    assert errors[1] < 2e-4  # rad, after ~60 rad of travel
    assert errors[0] / errors[1] > 8.0  # fourth-order convergence (16 ideally)


def test_undamped_run_with_rotor_inertia_conserves_energy():
    """20 s undriven swing at 1 kHz: with the reflected rotor inertia RK4 keeps the energy; the
    bare linkage (the paper-notes trap) whips through the dead centres and loses it."""
    results = {}
    for name, rotor, gearbox in (('rotor', 1.0e-4, 2.0e-5), ('bare', 0.0, 0.0)):
        dynamics = LinkageDynamics(variant(LOSSLESS, motor={'rotor_inertia': rotor},
                                           reducer={'inertia': gearbox}))
        start = dynamics.energy(1.0, 0.0)
        for dt in (1e-3, 5e-4):
            plant = Plant(dynamics, crank_angle=1.0, crank_velocity=0.0)
            worst = 0.0
            for _ in range(round(20.0 / dt)):
                q, qd, _ = plant.step(0.0, dt)
                worst = max(worst, abs(dynamics.energy(q, qd) - start))
            results[name, dt] = worst
    scale = 10.0  # J, the energy exchanged in each swing of this run
    assert results['rotor', 1e-3] < 1e-5 * scale
    assert results['rotor', 1e-3] / results['rotor', 5e-4] > 8.0
    assert results['bare', 1e-3] > 1000.0 * results['rotor', 1e-3]


def test_feedforward_refuses_non_finite_motion():
    dynamics = LinkageDynamics(default_config())
    for bad in ((float('nan'), 0.0, 0.0), (1.0, float('inf'), 0.0), (1.0, 0.0, float('nan'))):
        with pytest.raises(ValueError, match='not finite'):
            dynamics.feedforward_torque(*bad)


def test_plant_rejects_bad_steps():
    plant = Plant(LinkageDynamics(default_config()))
    with pytest.raises(ValueError):
        plant.step(0.0, 0.0)
    with pytest.raises(ValueError):
        plant.step(float('nan'), 1e-3)
    with pytest.raises(ValueError):
        plant.reset(float('inf'))


def test_linkage_reused_by_dynamics():
    config = default_config()
    linkage = Linkage(config)
    assert LinkageDynamics(config, linkage=linkage).linkage is linkage
