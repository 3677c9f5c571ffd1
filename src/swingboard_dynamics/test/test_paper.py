"""The paper audit table (issue 16): every row says what was computed, how and which test set
its status; statuses follow from those computations (no literal True); one-sided checks say so;
the joint-force row is there; docs/dynamics.md carries the tool's table unedited."""

import pathlib

import pytest

from swingboard_dynamics import default_config
from swingboard_dynamics import paper

REPO = pathlib.Path(__file__).resolve().parents[3]


@pytest.fixture(scope='module')
def claims():
    return {claim.topic: claim for claim in paper.compare(default_config())}


def test_every_row_names_computation_method_and_test(claims):
    for claim in claims.values():
        assert claim.computed and claim.method and claim.test and claim.reason, claim.topic
        if claim.status == paper.NOT_A_CLAIM:
            assert claim.passed is None
        elif claim.status == paper.MASS_DEPENDENT:
            assert claim.passed in (True, False)
        else:
            assert claim.status == (paper.CONSISTENT if claim.passed else paper.INCONSISTENT)


def test_one_sided_checks_are_labelled(claims):
    for topic in ('energy conservation', 'periodicity', 'Newton-Euler vs Lagrange',
                  'joint force at B vs crank torque'):
        assert claims[topic].test.startswith('one-sided'), topic


def test_energy_row_is_per_oscillation_with_the_maximum_error(claims):
    row = claims['energy conservation']
    assert 'J per oscillation' in row.computed and 'max error' in row.computed
    assert 'without the rotor/reducer inertia' in row.computed
    assert 'per cycle' not in row.computed


def test_joint_force_row_compares_the_torque_with_the_force_at_b(claims):
    row = claims['joint force at B vs crank torque']
    assert '23.41 N' in row.paper and '= 236 N at least' in row.computed
    assert row.status == paper.INCONSISTENT and row.passed is False


def test_periodicity_is_open_loop(claims):
    assert 'open loop' in claims['periodicity'].method
    assert 'no feedback' in claims['periodicity'].method


def test_sine_drive_row_shows_the_converged_range(claims):
    row = claims['drive 2.5 sin(2 pi t) N m from rest']
    assert 'crank range [-278.9, +63.5] deg in 20 s' in row.computed
    assert 'net -0.25 turns' in row.computed and 'every stage' in row.method
    assert row.passed is False and row.status == paper.MASS_DEPENDENT


def test_statuses_follow_the_computations(monkeypatch):
    """Break each computation the consistent rows name: their statuses flip."""
    real_analyze = paper.analyze

    def skewed_analyze(dynamics, **kwargs):
        report = real_analyze(dynamics, **kwargs)
        forces = report['arrays']['forces']
        report['arrays']['forces'] = forces._replace(crank_torque=forces.crank_torque + 0.01)
        return report

    def drifting(dynamics, **kwargs):
        return {'per_oscillation_j': 0.5, 'max_energy_error_j': 1.0, 'oscillations': 6.0,
                'duration_s': 10.0, 'dt_s': 1e-3, 'diverged': False}

    def aperiodic(dynamics, **kwargs):
        return {'cycle_match_percent': 99.0, 'speed_difference_rad_s': 0.02,
                'angle_difference_rad': 0.1, 'dt_s': 1e-3}

    monkeypatch.setattr(paper, 'analyze', skewed_analyze)
    monkeypatch.setattr(paper, 'energy_drift', drifting)
    monkeypatch.setattr(paper, 'open_loop_periodicity', aperiodic)
    broken = {claim.topic: claim for claim in paper.compare(default_config())}
    for topic in ('Newton-Euler vs Lagrange', 'energy conservation', 'periodicity'):
        assert broken[topic].status == paper.INCONSISTENT, topic


def test_docs_carry_the_tool_table_unedited(claims):
    text = (REPO / 'docs' / 'dynamics.md').read_text()
    table = paper.format_claims(list(claims.values()))
    assert table in text  # regenerate with: swingboard-analyze paper (see docs/dynamics.md)
