"""Newton-Euler joint forces against the Lagrangian model and global equilibrium, stresses
against beam formulas, and the cycle analysis' bookkeeping."""

import math

import numpy as np
import pytest

from swingboard_dynamics import LinkageDynamics, config_from_dict, default_config
from swingboard_dynamics.analysis import analyze, constant_speed_motion, energy_drift, periodicity
from swingboard_dynamics.config import deep_merge
from swingboard_dynamics.dynamics import rocker_bodies
from swingboard_dynamics.forces import joint_forces, link_stresses

BASE = {'links': {'crank': 0.122, 'coupler': 0.326, 'rocker': 0.285, 'ground': 0.375,
                  'board_extension': 0.2}}
Q = np.linspace(-1.0, 2 * math.pi + 1.0, 731)


def design(**overrides):
    return config_from_dict(deep_merge(BASE, overrides))


DESIGNS = [
    design(),
    design(ground_angle_deg=-30.0, assembly='crossed',
           mass_model={'spring': {'stiffness': 2.0}, 'load': {'offset': 0.05},
                       'counterweight': {'mass': 3.0, 'distance': 0.1, 'angle_deg': 200.0},
                       'damping': {'B': 0.3, 'C': 0.1}, 'coulomb': {'C': 0.2},
                       'links': {'coupler': {'material': 'steel_s235', 'diameter': 0.012,
                                             'centre_of_mass': [0.12, -0.01], 'inertia': 0.003}}}),
]


@pytest.mark.parametrize('config', DESIGNS)
@pytest.mark.parametrize('qd, qdd', [(0.0, 0.0), (2.0, 0.0), (-1.5, 4.0), (0.02, -6.0)])
def test_newton_euler_crank_torque_equals_lagrange(config, qd, qdd):
    dynamics = LinkageDynamics(config)
    forces = joint_forces(dynamics, Q, qd, qdd)
    lagrange = dynamics.inverse_dynamics(Q, np.full_like(Q, qd), np.full_like(Q, qdd)).total
    scale = np.max(np.abs(lagrange))
    assert np.max(np.abs(forces.crank_torque - lagrange)) < 1e-12 * max(scale, 1.0)


@pytest.mark.parametrize('config', DESIGNS)
def test_ground_reactions_balance_gravity_and_inertia_of_all_bodies(config):
    dynamics = LinkageDynamics(config)
    qd, qdd = 1.7, -2.5
    forces = joint_forces(dynamics, Q, qd, qdd)
    g = -1j * config.gravity
    net = sum(body.mass * (body.acceleration - g)
              for link in forces.links.values() for body in link[3])
    assert np.max(np.abs(forces.A + forces.D - net)) < 1e-10


def test_coupler_without_mass_is_a_two_force_member():
    massless = {'material': 'aluminium_6061_t6', 'diameter': 0.01, 'mass': 0.0, 'inertia': 0.0}
    config = design(mass_model={'links': {'coupler': massless},
                                'damping': {'A': 0.0, 'B': 0.0, 'C': 0.0, 'D': 0.0},
                                'coulomb': {'A': 0.0, 'B': 0.0, 'C': 0.0, 'D': 0.0}})
    dynamics = LinkageDynamics(config)
    forces = joint_forces(dynamics, Q, 2.0, 1.0)
    along = np.exp(1j * (dynamics.linkage.cycle(Q)['coupler_angle'] + config.ground_angle))
    assert np.max(np.abs(forces.B - forces.C)) < 1e-12
    assert np.max(np.abs((forces.C * np.conj(along)).imag)) < 1e-10  # along the coupler line


def test_static_lever_stress_matches_beam_formula():
    """Massless links, a point load W at E, at rest: the rocker's bending moment peaks at C
    with W cos(beta) * CE; the crank root carries the holding torque, the shaft twists."""
    massless = {'material': 'aluminium_6061_t6', 'diameter': 0.01, 'mass': 0.0, 'inertia': 0.0}
    config = design(mass_model={
        'links': {'crank': massless, 'coupler': massless, 'rocker': massless},
        'board': {'mass': 0.0}, 'load': {'mass': 5.0, 'distance': 0.485, 'inertia': 0.0}})
    dynamics = LinkageDynamics(config)
    section_modulus = math.pi * 0.01 ** 3 / 32.0
    for q in (0.3, 1.7, 4.0):
        forces = joint_forces(dynamics, np.array([q]), 0.0, 0.0)
        stresses = link_stresses(dynamics, forces)
        beta = dynamics.linkage.rocker_angle(q) + config.ground_angle
        moment = 5.0 * config.gravity * abs(math.cos(beta)) * 0.2
        axial = abs(5.0 * config.gravity * math.sin(beta)) / (math.pi * 0.01 ** 2 / 4)
        assert stresses['rocker'].bending == pytest.approx(moment / section_modulus, rel=1e-6)
        assert stresses['rocker'].critical_section == pytest.approx(0.285, rel=1e-6)
        assert stresses['rocker'].axial >= axial * (1 - 1e-9)  # beyond C: the load alone
        holding = abs(dynamics.feedforward_torque(q, 0.0, 0.0))
        assert stresses['crank'].bending == pytest.approx(holding / section_modulus, rel=1e-6)
        assert stresses['crank_shaft'].torsion == pytest.approx(
            holding / (2 * section_modulus), rel=1e-6)
        assert stresses['crank_shaft'].von_mises == pytest.approx(
            math.sqrt(3) * stresses['crank_shaft'].torsion)
        assert stresses['rocker'].safety_factor == pytest.approx(276e6 / stresses['rocker'].von_mises)


def test_weaker_material_lowers_the_safety_factor():
    weak = design(mass_model={'links': {name: {'material': 'aluminium_5052_h32', 'diameter': 0.01}
                                        for name in ('crank', 'coupler', 'rocker')}})
    strong = analyze(LinkageDynamics(design()), with_checks=False)
    weaker = analyze(LinkageDynamics(weak), with_checks=False)
    assert weaker['min_safety_factor'] < strong['min_safety_factor']
    assert weaker['stress_mpa']['crank']['material'] == 'aluminium_5052_h32'


@pytest.fixture(scope='module')
def report():
    return analyze(LinkageDynamics(default_config()))


def test_analysis_has_the_documented_keys(report):
    for key in ('grashof_class', 'rocker_swing_deg', 'transmission_angle_deg', 'points',
                'torque_nm', 'power_w', 'energy_per_cycle_j', 'joint_force_n',
                'min_safety_factor', 'motor', 'checks'):
        assert key in report
    for point in ('C', 'E'):
        assert set(report['points'][point]) >= {'stroke_vertical_m', 'stroke_horizontal_m',
                                                'peak_speed_m_s', 'peak_accel_m_s2'}
    for part in ('inertial', 'gravity', 'damping', 'total'):
        assert set(report['torque_nm'][part]) == {'peak', 'rms'}
    assert set(report['joint_force_n']) == {'A', 'B', 'C', 'D'}


def test_crank_pin_kinematics_has_the_circle_answer(report):
    a, w = 0.122, 2.0
    b_point = report['points']['B']
    assert b_point['stroke_vertical_m'] == pytest.approx(2 * a, rel=1e-6)
    assert b_point['peak_speed_m_s'] == pytest.approx(a * w)
    assert b_point['peak_accel_m_s2'] == pytest.approx(a * w * w)


def test_energy_bookkeeping_over_a_closed_cycle(report):
    net = report['energy_j']['net']
    assert abs(net['gravity']) < 1e-9 and abs(net['inertial']) < 1e-9 and abs(net['spring']) < 1e-9
    assert net['total'] == pytest.approx(net['damping'] + net['friction'] + net['coulomb'])
    assert report['energy_per_cycle_j'] == pytest.approx(net['total'])
    assert report['power_w']['mean'] == pytest.approx(net['total'] / report['cycle_period_s'])
    for part, positive in report['energy_j']['positive'].items():
        assert positive >= net[part] - 1e-12
    for part, values in report['torque_nm'].items():
        assert values['rms'] <= values['peak'] + 1e-12


def test_motor_requirements_follow_the_reducer(report):
    motor, torque = report['motor'], report['torque_nm']['total']
    assert motor['peak_speed_rpm'] == pytest.approx(2.0 * 10.0 * 60 / (2 * math.pi))
    assert torque['peak'] * 0.9 / 10 <= motor['peak_torque_nm'] <= torque['peak'] / 9.0 + 1e-12
    assert motor['peak_torque_margin'] == pytest.approx(3.8 / motor['peak_torque_nm'])
    assert report['crank_torque_limit_nm'] == pytest.approx(3.8 * 10 * 0.9)


def test_numerical_checks_are_tight(report):
    checks = report['checks']
    assert checks['loop_closure_residual_m'] < 1e-12
    assert checks['newton_euler_vs_lagrange_nm'] < 1e-11
    assert checks['energy']['per_oscillation_j'] < 1e-4 * checks['energy']['initial_energy_j']
    assert checks['energy']['max_energy_error_j'] < 1e-3 and checks['energy']['oscillations'] >= 2
    assert checks['periodicity']['cycle_match_percent'] > 99.999
    assert checks['rk4_vs_adaptive_reference']['angle_error_rad'] < 1e-4


def test_any_periodic_profile_can_be_analysed():
    dynamics = LinkageDynamics(default_config())
    period, samples = 4.0, 2000
    t = np.arange(samples) * period / samples
    # board-like oscillation of the crank about 2 rad (not a full revolution)
    q = 2.0 + 0.8 * np.sin(2 * math.pi * t / period)
    qd = 0.8 * 2 * math.pi / period * np.cos(2 * math.pi * t / period)
    qdd = -(2 * math.pi / period) ** 2 * (q - 2.0)
    result = analyze(dynamics, motion=(t, q, qd, qdd), with_checks=False)
    assert result['cycle_period_s'] == pytest.approx(period)
    # the board point's jerk includes the crank jerk (estimated from qdd): compare with the
    # analytic jerk of this sinusoid at the samples
    qddd = -(2 * math.pi / period) ** 2 * qd
    linkage = dynamics.linkage
    exact = max(np.linalg.norm(linkage.board_point_jerk(q[i], qd[i], qdd[i], qddd[i]))
                for i in range(0, samples, 5))
    assert result['points']['E']['peak_jerk_m_s3'] == pytest.approx(exact, rel=2e-3)
    assert abs(result['energy_j']['net']['gravity']) < 1e-6
    assert result['energy_per_cycle_j'] > 0.0


def test_energy_drift_and_periodicity_helpers():
    dynamics = LinkageDynamics(default_config())
    drift = energy_drift(dynamics, duration=2.0)
    assert drift['max_energy_error_j'] < 1e-4
    match = periodicity(dynamics, cycles=3)
    assert match['speed_difference_rad_s'] < 1e-6
    assert rocker_bodies(dynamics.config, None)[0][0] > 0.0
    assert constant_speed_motion(2.0, 10)[0][-1] == pytest.approx(0.9 * math.pi)
