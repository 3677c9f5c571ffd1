"""Kinematics: loop closure, finite-difference derivatives, dead centres, inverse kinematics,
a symmetric linkage with a closed-form answer, Grashof classes."""

import math

import numpy as np
import pytest

from swingboard_dynamics import ConfigError, Linkage, config_from_dict, default_config, grashof_class

ANGLES = np.linspace(-7.0, 7.0, 57)


def design(crank, coupler, rocker, ground, extension=0.2, ground_angle_deg=0.0, assembly='open'):
    return config_from_dict({
        'links': {'crank': crank, 'coupler': coupler, 'rocker': rocker, 'ground': ground,
                  'board_extension': extension},
        'ground_angle_deg': ground_angle_deg, 'assembly': assembly})


@pytest.fixture(params=[('open', 0.0), ('crossed', 0.0), ('open', 25.0), ('crossed', -40.0)])
def linkage(request):
    assembly, ground_angle = request.param
    config = default_config().with_lengths(assembly=assembly,
                                           ground_angle=math.radians(ground_angle))
    return Linkage(config)


def test_loop_closes_at_every_crank_angle(linkage):
    config = linkage.config
    d_point = config.ground * np.array([math.cos(config.ground_angle), math.sin(config.ground_angle)])
    for q in ANGLES:
        pose = linkage.solve(q)
        assert np.linalg.norm(pose.B) == pytest.approx(config.crank, rel=1e-12)
        assert np.linalg.norm(pose.C - pose.B) == pytest.approx(config.coupler, rel=1e-12)
        assert np.linalg.norm(pose.C - d_point) == pytest.approx(config.rocker, rel=1e-12)
        assert np.linalg.norm(pose.E - pose.C) == pytest.approx(config.board_extension, rel=1e-12)
        # E lies on the rocker line beyond C
        assert np.dot(pose.E - pose.C, pose.C - d_point) > 0.0
        # angles reproduce the points (coupler angle measured from the ground line)
        world = pose.coupler_angle + config.ground_angle
        assert pose.B + config.coupler * np.array([math.cos(world), math.sin(world)]) == \
            pytest.approx(pose.C, abs=1e-12)


def test_open_branch_keeps_rocker_left_of_ground_line():
    for assembly, side in (('open', 1.0), ('crossed', -1.0)):
        linkage = Linkage(default_config().with_lengths(assembly=assembly))
        for q in ANGLES:
            assert side * math.sin(linkage.rocker_angle(q)) > 0.0


def test_angle_derivatives_match_finite_differences(linkage):
    h = 1e-4
    for q in ANGLES[::3]:
        u1, v1, u2, v2, u3, v3 = linkage.angle_derivatives(q)
        t2 = [linkage.solve(q + k * h).coupler_angle for k in (-1, 0, 1)]
        t3 = [linkage.rocker_angle(q + k * h) for k in (-1, 0, 1)]
        for values, first, second in ((t2, u1, u2), (t3, v1, v2)):
            assert (values[2] - values[0]) / (2 * h) == pytest.approx(first, rel=1e-6, abs=1e-8)
            assert (values[2] - 2 * values[1] + values[0]) / h ** 2 == pytest.approx(
                second, rel=1e-5, abs=1e-5)
        # third derivatives: central difference of the (already checked) analytic second ones
        before, after = linkage.angle_derivatives(q - 1e-5), linkage.angle_derivatives(q + 1e-5)
        assert (after[2] - before[2]) / 2e-5 == pytest.approx(u3, rel=1e-6, abs=1e-7)
        assert (after[3] - before[3]) / 2e-5 == pytest.approx(v3, rel=1e-6, abs=1e-7)


def crank_path(t):
    """A crank motion with non-zero velocity, acceleration and jerk."""
    return 0.3 + 1.7 * t + 0.9 * t ** 2 - 2.0 * t ** 3


def crank_path_derivatives(t):
    return 1.7 + 1.8 * t - 6.0 * t ** 2, 1.8 - 12.0 * t, -12.0


@pytest.mark.parametrize('point', ['B', 'C', 'E'])
def test_point_motion_matches_finite_differences_in_time(linkage, point):
    h = 1e-4
    weights = {-2: 1.0, -1: -8.0, 1: 8.0, 2: -1.0}  # fourth-order central difference / (12 h)
    for t in (0.0, 0.4, 1.1, 2.3):
        qd, qdd, qddd = crank_path_derivatives(t)
        pos, vel, acc, jerk = linkage.point_motion(point, crank_path(t), qd, qdd, qddd)
        samples = {k: linkage.point_motion(point, crank_path(t + k * h),
                                           *crank_path_derivatives(t + k * h)) for k in weights}
        for order, exact in ((0, vel), (1, acc), (2, jerk)):
            estimate = sum(w * samples[k][order] for k, w in weights.items()) / (12 * h)
            scale = np.linalg.norm(exact) + 1.0
            assert np.linalg.norm(estimate - exact) < 1e-7 * scale
        assert pos == pytest.approx(getattr(linkage.solve(crank_path(t)), point), abs=1e-14)


def test_board_point_helpers_agree_with_point_motion():
    linkage = Linkage(default_config())
    full = linkage.point_motion('E', 1.2, 2.0, -1.0, 3.0)
    assert all(np.array_equal(x, y) for x, y in zip(linkage.board_point_motion(1.2, 2.0, -1.0),
                                                     full[:3]))
    assert np.array_equal(linkage.board_point_jerk(1.2, 2.0, -1.0, 3.0), full[3])


def test_dead_centres_are_the_extremes_and_reversals(linkage):
    dense = np.linspace(0.0, 2 * math.pi, 200001)
    rocker = linkage.cycle(dense)['rocker_angle']
    assert linkage.rocker_min == pytest.approx(rocker.min(), abs=1e-9)
    assert linkage.rocker_max == pytest.approx(rocker.max(), abs=1e-9)
    q_low, q_high = linkage.dead_centre_crank_angles()
    assert linkage.rocker_angle(q_low) == pytest.approx(linkage.rocker_min, abs=1e-12)
    assert linkage.rocker_angle(q_high) == pytest.approx(linkage.rocker_max, abs=1e-12)
    assert linkage.rocker_derivatives(q_low)[0] == pytest.approx(0.0, abs=1e-9)
    assert linkage.rocker_derivatives(q_high)[0] == pytest.approx(0.0, abs=1e-9)
    low, high = linkage.board_angle_limits()
    assert high - low == pytest.approx(linkage.rocker_swing)
    assert linkage.board_angle(q_low) == pytest.approx(low, abs=1e-12)


def test_neutral_defaults_to_mid_swing_and_is_configurable():
    linkage = Linkage(default_config())
    low, high = linkage.board_angle_limits()
    assert low == pytest.approx(-high)
    config = default_config().with_lengths(board_neutral_rocker_angle=math.radians(100.0))
    shifted = Linkage(config)
    assert shifted.board_angle(1.0) == pytest.approx(linkage.rocker_angle(1.0) - math.radians(100.0))


def test_symmetric_linkage_has_closed_form_swing_and_unit_time_ratio():
    # a^2 + d^2 = b^2 + c^2 puts both dead-centre positions of C on one line through A:
    # time ratio 1 and the chord C1C2 = 2a, so the swing is 2 asin(a / c).
    a, b, c = 0.1, 0.4, 0.3
    d = math.sqrt(b * b + c * c - a * a)
    linkage = Linkage(design(a, b, c, d))
    assert linkage.time_ratio == pytest.approx(1.0, abs=1e-12)
    assert linkage.forward_stroke_angle == pytest.approx(math.pi, abs=1e-12)
    assert linkage.rocker_swing == pytest.approx(2.0 * math.asin(a / c), abs=1e-12)
    q_low, q_high = linkage.dead_centre_crank_angles()
    assert (q_high - q_low) % (2 * math.pi) == pytest.approx(math.pi, abs=1e-12)


def test_known_pose_of_a_right_angled_configuration():
    # crank 0.1 at q = 90 deg, D at 0.3: |BD| = sqrt(0.1)... choose b, c so that C = (0.3, 0.2)
    b = math.hypot(0.3, 0.1)
    linkage = Linkage(design(0.1, b, 0.2, 0.3))
    pose = linkage.solve(math.pi / 2)
    assert pose.C == pytest.approx([0.3, 0.2], abs=1e-12)
    assert pose.rocker_angle == pytest.approx(math.pi / 2, abs=1e-12)
    assert pose.coupler_angle == pytest.approx(math.atan2(0.1, 0.3), abs=1e-12)


@pytest.mark.parametrize('stroke', ['forward', 'return'])
def test_board_inverse_kinematics_round_trip(linkage, stroke):
    low, high = linkage.board_angle_limits()
    for board in np.linspace(low, high, 23):
        q = linkage.crank_angle_for_board_angle(board, stroke)
        assert linkage.board_angle(q) == pytest.approx(board, abs=1e-10)
        if low < board < high:
            assert linkage.stroke_of(q) == stroke
            v1 = linkage.rocker_derivatives(q)[0]
            assert (v1 > 0) == (stroke == 'forward')


def test_board_motion_inverse_matches_forward_chain():
    linkage = Linkage(default_config())
    for q in (0.9, 2.0, 4.5, 5.5):
        qd, qdd = 1.3, -0.7
        v1, v2, _ = linkage.rocker_derivatives(q)
        board, board_rate, board_accel = linkage.board_angle(q), v1 * qd, v2 * qd * qd + v1 * qdd
        result = linkage.crank_motion_for_board_motion(board, board_rate, board_accel,
                                                       linkage.stroke_of(q))
        assert result == pytest.approx((q % (2 * math.pi), qd, qdd), rel=1e-9, abs=1e-9)


def test_board_inverse_kinematics_rejects_bad_input():
    linkage = Linkage(default_config())
    low, high = linkage.board_angle_limits()
    with pytest.raises(ValueError, match='outside the reach'):
        linkage.crank_angle_for_board_angle(high + 0.01, 'forward')
    with pytest.raises(ValueError, match='stroke'):
        linkage.crank_angle_for_board_angle(0.0, 'sideways')
    with pytest.raises(ValueError, match='dead centre'):
        linkage.crank_motion_for_board_motion(high, 0.1, 0.0, 'forward')


def test_cycle_arrays_match_scalar_solution(linkage):
    cycle = linkage.cycle(ANGLES)
    for i, q in enumerate(ANGLES):
        pose = linkage.solve(q)
        assert cycle['rocker_angle'][i] == pytest.approx(pose.rocker_angle, abs=1e-13)
        assert cycle['coupler_angle'][i] == pytest.approx(pose.coupler_angle, abs=1e-13)
        assert [cycle['E'][i].real, cycle['E'][i].imag] == pytest.approx(pose.E, abs=1e-13)
        assert cycle['transmission_angle'][i] == pytest.approx(linkage.transmission_angle(q))
        assert cycle['v2'][i] == pytest.approx(linkage.rocker_derivatives(q)[1], abs=1e-12)


def test_transmission_angle_is_the_angle_between_coupler_and_rocker(linkage):
    for q in ANGLES[::5]:
        pose = linkage.solve(q)
        d_point = linkage.config.ground * np.array([math.cos(linkage.config.ground_angle),
                                                    math.sin(linkage.config.ground_angle)])
        to_b, to_d = pose.B - pose.C, d_point - pose.C
        expected = math.acos(np.dot(to_b, to_d) / np.linalg.norm(to_b) / np.linalg.norm(to_d))
        assert linkage.transmission_angle(q) == pytest.approx(expected, abs=1e-10)


@pytest.mark.parametrize('lengths, expected', [
    ((0.122, 0.326, 0.285, 0.375), 'crank-rocker'),
    ((0.4, 0.3, 0.35, 0.1), 'double-crank'),
    ((0.35, 0.3, 0.1, 0.4), 'rocker-crank'),
    ((0.3, 0.1, 0.35, 0.4), 'double-rocker'),
    ((0.1, 0.3, 0.2, 0.4), 'change-point'),
    ((0.3, 0.3, 0.35, 0.4), 'triple-rocker'),
])
def test_grashof_classes(lengths, expected):
    assert grashof_class(*lengths) == expected


def test_non_closing_and_non_crank_rocker_linkages_are_refused():
    with pytest.raises(ConfigError, match='cannot close'):
        grashof_class(0.1, 0.1, 0.1, 0.5)
    with pytest.raises(ConfigError, match='positive'):
        grashof_class(-0.1, 0.3, 0.3, 0.4)
    with pytest.raises(ConfigError, match='double-rocker'):
        Linkage(design(0.3, 0.1, 0.35, 0.4))
    with pytest.raises(ConfigError, match='cannot close'):
        Linkage(design(0.1, 0.1, 0.1, 0.5))
    with pytest.raises(ValueError, match='finite'):
        Linkage(default_config()).solve(float('nan'))
