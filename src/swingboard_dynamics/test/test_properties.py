"""Properties over random crank-rocker designs (hypothesis): Newton-Euler equals Lagrange,
board inverse kinematics inverts the forward map, forward dynamics inverts inverse dynamics."""

import math

import numpy as np
from hypothesis import assume, given, settings, strategies as st

from swingboard_dynamics import LinkageDynamics, config_from_dict, grashof_class
from swingboard_dynamics.forces import joint_forces

lengths = st.floats(0.1, 0.6)


@st.composite
def designs(draw):
    coupler, rocker, ground = draw(lengths), draw(lengths), draw(lengths)
    longest = max(coupler, rocker, ground)
    # the crank is the shortest link and s + l <= p + q - 2 % of l (away from change-point)
    crank_max = min(coupler, rocker, ground, coupler + rocker + ground - 2.02 * longest)
    assume(crank_max > 0.02)
    crank = crank_max * draw(st.floats(0.2, 0.95))
    assert grashof_class(crank, coupler, rocker, ground) == 'crank-rocker'
    return config_from_dict({
        'links': {'crank': crank, 'coupler': coupler, 'rocker': rocker, 'ground': ground,
                  'board_extension': draw(st.floats(0.0, 0.3))},
        'ground_angle_deg': draw(st.floats(-60.0, 60.0)),
        'assembly': draw(st.sampled_from(['open', 'crossed'])),
        'mass_model': {'load': {'mass': draw(st.floats(0.0, 8.0)),
                                'distance': draw(st.floats(0.0, 0.6)),
                                'offset': draw(st.floats(-0.05, 0.05))},
                       'spring': {'stiffness': draw(st.floats(0.0, 5.0))}}})


@settings(max_examples=40, deadline=None)
@given(designs(), st.floats(-4.0, 4.0), st.floats(-10.0, 10.0))
def test_newton_euler_equals_lagrange_for_any_design(config, qd, qdd):
    dynamics = LinkageDynamics(config)
    q = np.linspace(0.0, 2 * math.pi, 97)
    lagrange = dynamics.inverse_dynamics(q, np.full_like(q, qd), np.full_like(q, qdd)).total
    newton_euler = joint_forces(dynamics, q, qd, qdd).crank_torque
    assert np.max(np.abs(newton_euler - lagrange)) <= 1e-9 * (1.0 + np.max(np.abs(lagrange)))


@settings(max_examples=40, deadline=None)
@given(designs(), st.floats(0.02, 0.98), st.sampled_from(['forward', 'return']))
def test_board_inverse_kinematics_inverts_forward_map(config, fraction, stroke):
    linkage = LinkageDynamics(config).linkage
    low, high = linkage.board_angle_limits()
    board = low + fraction * (high - low)
    q = linkage.crank_angle_for_board_angle(board, stroke)
    assert abs(linkage.board_angle(q) - board) < 1e-9
    assert linkage.stroke_of(q) == stroke


@settings(max_examples=40, deadline=None)
@given(designs(), st.floats(-10.0, 10.0), st.floats(-4.0, 4.0), st.floats(-10.0, 10.0))
def test_forward_dynamics_inverts_inverse_dynamics(config, q, qd, qdd):
    dynamics = LinkageDynamics(config)
    torque = dynamics.feedforward_torque(q, qd, qdd)
    assert abs(dynamics.forward_acceleration(q, qd, torque) - qdd) < 1e-8 * (1 + abs(qdd))
