"""Optimisation (issue 16): bounded by starts and evaluations (never by wall time), the same
seed gives the same design, the base design is validated first, the peak objective is smooth
(epigraph form)."""

import copy
import math
import pathlib

import numpy as np
import pytest
import yaml

from swingboard_dynamics import ConfigError, config_from_dict, default_config
from swingboard_dynamics import optimize as optimize_module
from swingboard_dynamics.cli import main
from swingboard_dynamics.optimize import DesignLimits, optimise_lengths

LIMITS = DesignLimits(flexion_deg=28.0, extension_deg=38.0)
REPO = pathlib.Path(__file__).resolve().parents[3]
SHIPPED = yaml.safe_load((REPO / 'config' / 'linkage.yaml').read_text())


def lengths(result):
    c = result.config
    return (c.crank, c.coupler, c.rocker, c.ground)


@pytest.fixture(scope='module')
def reference():
    return optimise_lengths(default_config(), LIMITS, starts=3, seed=7)


def test_same_seed_same_design_whatever_the_clock_says(reference, monkeypatch):
    """A clock that jumps 100 s per reading (a slow, loaded machine) changes nothing: the work
    is bounded by starts and evaluations only."""
    ticks = iter(range(0, 10 ** 9, 100))
    monkeypatch.setattr(optimize_module.time, 'perf_counter', lambda: float(next(ticks)))
    slow = optimise_lengths(default_config(), LIMITS, starts=3, seed=7)
    assert lengths(slow) == lengths(reference)
    assert (slow.starts, slow.evaluations) == (reference.starts, reference.evaluations) == (
        3, reference.evaluations)
    assert reference.feasible
    assert reference.metrics['objective_nm'] == slow.metrics['objective_nm']


def test_evaluation_budget_bounds_the_work():
    result = optimise_lengths(default_config(), LIMITS, starts=8, seed=7, max_evaluations=40)
    assert result.evaluations <= 40 and result.budget_exhausted
    again = optimise_lengths(default_config(), LIMITS, starts=8, seed=7, max_evaluations=40)
    assert lengths(again) == lengths(result) and again.evaluations == result.evaluations


def test_peak_objective_is_in_epigraph_form(reference, monkeypatch):
    """SLSQP gets the epigraph problem: variables (lengths, s), objective s, constraints
    s -+ tau_i / scale >= 0 at every sample; the peak found is max |tau| of the design."""
    import scipy.optimize
    from swingboard_dynamics import LinkageDynamics
    from swingboard_dynamics.analysis import constant_speed_motion
    seen = []
    real_minimize = scipy.optimize.minimize

    def spy(fun, x0, **kwargs):
        seen.append((fun, np.array(x0, dtype=float), kwargs))
        return real_minimize(fun, x0, **kwargs)

    monkeypatch.setattr(scipy.optimize, 'minimize', spy)
    optimise_lengths(default_config(), LIMITS, starts=1, seed=7)
    fun, x0, kwargs = seen[0]
    assert x0.size == 5                          # four lengths and the epigraph variable
    z = x0.copy()
    z[4] += 0.25
    assert fun(z) == pytest.approx(fun(x0) + 0.25)   # linear in s, blind to the lengths
    assert fun(np.append(x0[:4] * 1.01, x0[4])) == fun(x0)
    cons = kwargs['constraints'][0]['fun'](x0)
    assert cons.size >= 2 * 180 and np.min(cons[-360:]) == pytest.approx(0.0, abs=1e-12)
    _, q, qd, qdd = constant_speed_motion(reference.config.crank_speed, 180)
    torque = LinkageDynamics(reference.config).inverse_dynamics(q, qd, qdd).total
    assert reference.metrics['objective_nm'] == pytest.approx(float(np.max(np.abs(torque))),
                                                              rel=1e-12)
    assert reference.metrics['objective_nm'] < 7.81  # better than the shipped design's peak


def with_links(**links):
    data = copy.deepcopy(SHIPPED)
    data['links'].update(links)
    return data


@pytest.mark.parametrize('data, message', [
    (with_links(ground=1.0), 'cannot close'),
    (with_links(crank=0.4), 'crank-rocker'),
])
def test_base_design_is_validated_first(data, message):
    with pytest.raises(ConfigError, match='base design rejected before optimising: .*' + message):
        optimise_lengths(config_from_dict(data), LIMITS, starts=2)


def test_cli_rejects_a_bad_base_design_and_writes_nothing(capsys, tmp_path):
    path = tmp_path / 'base.yaml'
    path.write_text(yaml.safe_dump(with_links(crank=0.4)))
    out_file = tmp_path / 'design.yaml'
    code = main(['optimize', '--config', str(path), '--flexion-deg', '28', '--extension-deg',
                 '38', '--starts', '2', '--out', str(out_file)])
    captured = capsys.readouterr()
    assert code == 1 and 'FEASIBLE' not in captured.out
    assert 'base design rejected' in captured.err and captured.err.count('\n') == 1
    assert not out_file.exists()
