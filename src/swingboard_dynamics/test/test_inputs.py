"""Malformed inputs (issue 16): plausibility bounds with units, degenerate mass models, finite
results, design warnings near change points, no silent NaN from the Freudenstein kernel."""

import copy
import math
import pathlib
import subprocess
import sys

import numpy as np
import pytest
import yaml

from swingboard_dynamics import (ConfigError, LinkageDynamics, config_from_dict, config_to_dict,
                                 default_config)
from swingboard_dynamics._kernels import ARRAY, SCALAR
from swingboard_dynamics.cli import main

REPO = pathlib.Path(__file__).resolve().parents[3]
SHIPPED = yaml.safe_load((REPO / 'config' / 'linkage.yaml').read_text())


def numeric_leaves(data, path=()):
    for key, value in data.items():
        if isinstance(value, dict):
            yield from numeric_leaves(value, path + (key,))
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            yield path + (key,)


def with_value(data, path, value):
    changed = copy.deepcopy(data)
    node = changed
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return changed


@pytest.mark.parametrize('path', list(numeric_leaves(config_to_dict(default_config()))),
                         ids='.'.join)
@pytest.mark.parametrize('value', [1e300, -1e300])
def test_every_configuration_value_has_plausibility_bounds(path, value):
    data = with_value(config_to_dict(default_config()), path, value)
    with pytest.raises(ConfigError) as caught:
        config_from_dict(data)
    assert '.'.join(path) in str(caught.value)


def test_bound_messages_carry_units():
    data = with_value(SHIPPED, ('mass_model', 'board', 'mass'), 1e300)
    with pytest.raises(ConfigError, match=r'mass_model.board.mass = 1e\+300 kg is outside the '
                                          r'plausible range \[0, 1000\] kg'):
        config_from_dict(data)
    data = with_value(SHIPPED, ('crank_speed_rad_s',), 1e200)
    with pytest.raises(ConfigError, match=r'crank_speed_rad_s .* rad/s'):
        config_from_dict(data)


def zero_masses():
    data = copy.deepcopy(SHIPPED)
    mm = data['mass_model']
    for link in mm['links'].values():
        link['mass'] = 0.0
    for body in ('board', 'load', 'counterweight'):
        mm[body]['mass'] = 0.0
    mm['board']['inertia'] = mm['load']['inertia'] = 0.0
    mm['motor']['rotor_inertia'] = mm['reducer']['inertia'] = 0.0
    return data


def test_all_zero_masses_are_a_clear_error():
    config = config_from_dict(zero_masses())
    with pytest.raises(ConfigError, match='degenerate mass model: the equivalent inertia'):
        LinkageDynamics(config)


def test_zero_rotor_with_massive_links_is_accepted():
    data = copy.deepcopy(SHIPPED)
    data['mass_model']['motor']['rotor_inertia'] = 0.0
    data['mass_model']['reducer']['inertia'] = 0.0
    LinkageDynamics(config_from_dict(data))  # the crank rod's own inertia about A is > 0


def scaled_lengths(factor):
    data = copy.deepcopy(SHIPPED)
    data['links'] = {k: v * factor for k, v in data['links'].items()}
    return data


MALFORMED = {
    'lengths_x1e150': (scaled_lengths(1e150), 'links.crank = 1.22e+149 m is outside'),
    'lengths_1e-160': (scaled_lengths(1e-160 / 0.375), 'links.crank = '),
    'mass_1e300': (with_value(SHIPPED, ('mass_model', 'load', 'mass'), 1e300),
                   'mass_model.load.mass = 1e+300 kg is outside'),
    'speed_1e200': (with_value(SHIPPED, ('crank_speed_rad_s',), 1e200),
                    'crank_speed_rad_s = 1e+200 rad/s is outside'),
    'zero_masses': (zero_masses(), 'degenerate mass model'),
}
COMMANDS = {'analyze': ['analyze', '--samples', '360'],
            'simulate': ['simulate', '--duration', '0.01'],
            'optimize': ['optimize', '--flexion-deg', '28', '--extension-deg', '38',
                         '--starts', '1'],
            'paper': ['paper']}


def run(capsys, argv):
    try:
        code = main(argv)
    except SystemExit as stop:
        code = stop.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.mark.parametrize('command', sorted(COMMANDS))
@pytest.mark.parametrize('case', sorted(MALFORMED))
def test_malformed_designs_give_one_clear_error_line(capsys, tmp_path, case, command):
    data, message = MALFORMED[case]
    path = tmp_path / f'{case}.yaml'
    path.write_text(yaml.safe_dump(data))
    code, out, err = run(capsys, COMMANDS[command] + ['--config', str(path)])
    assert code == 1, (out, err)
    assert err.startswith('swingboard-analyze: error: ') and err.count('\n') == 1, err
    assert message in err
    if case == 'lengths_1e-160':
        assert 'plausible range [0.001, 10] m' in err and 'cannot close' not in err
    assert 'Traceback' not in err + out and 'nan' not in out.lower()


@pytest.mark.parametrize('argv, message', [
    (['simulate', '--duration', '0.01', '--initial-speed-rad-s', '1e200'],
     '--initial-speed-rad-s must be between -1000 and 1000 rad/s'),
    (['simulate', '--duration', '0.01', '--initial-angle-deg', '1e300'], 'deg'),
    (['simulate', '--duration', '0.01', '--torque', 'sine:1e300,1'], 'N m'),
    (['simulate', '--duration', '0.01', '--torque', 'constant:1e300'], 'N m'),
    (['optimize', '--flexion-deg', '28', '--extension-deg', '38', '--max-width', '1e300'],
     '--max-width must be between 0.001 and 10 m'),
    (['analyze', '--samples', '100000000'], '--samples must be between'),
])
def test_out_of_range_options_give_one_clear_error_line(capsys, argv, message):
    code, out, err = run(capsys, argv)
    assert code == 1 and message in err and err.count('\n') == 1
    assert 'Traceback' not in err + out


def test_cli_subprocess_has_no_traceback_and_no_numpy_warning(tmp_path):
    path = tmp_path / 'huge.yaml'
    path.write_text(yaml.safe_dump(scaled_lengths(1e150)))
    result = subprocess.run([sys.executable, '-m', 'swingboard_dynamics.cli', 'simulate',
                             '--duration', '0.01', '--config', str(path)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 1 and result.stdout == ''
    assert result.stderr.count('\n') == 1 and 'RuntimeWarning' not in result.stderr


NEAR_CHANGE_POINT = {'crank': 0.1, 'coupler': 0.3, 'rocker': 0.3, 'ground': 0.497,
                     'board_extension': 0.1}


def test_design_near_a_change_point_is_warned_about(capsys, tmp_path):
    data = copy.deepcopy(SHIPPED)
    data['links'] = dict(NEAR_CHANGE_POINT)
    path = tmp_path / 'near.yaml'
    path.write_text(yaml.safe_dump(data))
    code, out, err = run(capsys, ['analyze', '--no-checks', '--samples', '360', '--config',
                                  str(path)])
    assert code == 0 and 'nan' not in out.lower()
    lines = err.splitlines()
    assert len(lines) == 2 and all(line.startswith('swingboard-analyze: warning: ')
                                   for line in lines)
    assert 'within 0.604 % of a change point' in lines[0]
    assert 'transmission angle' in lines[1] and '168.' in lines[1]
    from swingboard_dynamics.kinematics import design_warnings
    assert design_warnings(0.122, 0.326, 0.285, 0.375) == []  # the shipped design


def test_freudenstein_kernel_clips_rounding_above_one_at_a_change_point():
    """At an exact change point (0.1 + 0.4 = 0.2 + 0.3) and crank angle pi, K / R rounds to
    -1.0000000000000002: sqrt(1 - cos^2) of it was NaN (numpy) or a ValueError (math)."""
    a, b, c, d = 0.1, 0.2, 0.3, 0.4
    cq, sq = math.cos(math.pi), math.sin(math.pi)
    e_coef, f_coef = 2.0 * c * (d - a * cq), -2.0 * a * c * sq
    k_coef = b * b - a * a - c * c - d * d + 2.0 * a * d * cq
    assert abs(k_coef / math.hypot(e_coef, f_coef)) > 1.0  # the rounding this test is about
    c3, s3, t3 = SCALAR[4](cq, sq, a, b, c, d, 1.0)
    assert math.isfinite(t3) and c3 == pytest.approx(-1.0) and abs(s3) < 1e-7
    with np.errstate(all='raise'):
        _, angles = ARRAY[0](np.array([math.pi]), (a, b, c, d, 1.0))
    assert np.all(np.isfinite(angles))


def test_non_finite_results_are_named():
    from swingboard_dynamics.analysis import check_finite
    check_finite({'a': 1.0, 'motor': {'rated_torque_margin': math.inf}})
    with pytest.raises(ValueError, match=r'non-finite result analysis.torque_nm.total.peak'):
        check_finite({'torque_nm': {'total': {'peak': math.nan}}})
    with pytest.raises(ValueError, match='non-finite'):
        check_finite({'points': [1.0, np.float64(np.inf)]})
