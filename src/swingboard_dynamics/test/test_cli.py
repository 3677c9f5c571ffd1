"""swingboard-analyze: outputs of each sub-command and one clear error line for bad input."""

import csv
import json
import pathlib
import subprocess
import sys

import pytest
import yaml

from swingboard_dynamics import load_config
from swingboard_dynamics.cli import main

REPO = pathlib.Path(__file__).resolve().parents[3]
SHIPPED = str(REPO / 'config' / 'linkage.yaml')


def run(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as stop:
        code = stop.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_analyze_json_has_the_issue_keys(capsys):
    code, out, err = run(capsys, 'analyze', '--config', SHIPPED, '--json', '--samples', '720')
    assert code == 0 and err == ''
    report = json.loads(out)
    for key in ('grashof_class', 'rocker_swing_deg', 'transmission_angle_deg', 'points',
                'torque_nm', 'power_w', 'energy_per_cycle_j', 'joint_force_n', 'min_safety_factor'):
        assert key in report
    assert report['grashof_class'] == 'crank-rocker'
    assert set(report['transmission_angle_deg']) == {'min', 'max'}
    for point in ('C', 'E'):
        assert {'stroke_vertical_m', 'stroke_horizontal_m', 'peak_speed_m_s',
                'peak_accel_m_s2'} <= set(report['points'][point])
    for part in ('inertial', 'gravity', 'damping', 'total'):
        assert set(report['torque_nm'][part]) == {'peak', 'rms'}
    assert set(report['power_w']) == {'peak', 'mean'}
    assert set(report['joint_force_n']) == {'A', 'B', 'C', 'D'}
    assert report['checks']['newton_euler_vs_lagrange_nm'] < 1e-10


def test_analyze_human_report_and_plots(capsys, tmp_path):
    code, out, _ = run(capsys, 'analyze', '--no-checks', '--plot', str(tmp_path / 'plots'),
                       '--samples', '360')
    assert code == 0
    assert 'rocker swing: 51.80 deg' in out and 'minimum safety factor' in out
    for name in ('loci', 'kinematics', 'torque', 'joint_forces'):
        data = (tmp_path / 'plots' / f'{name}.png').read_bytes()
        assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 5000


def test_simulate_writes_csv(capsys, tmp_path):
    out_csv = tmp_path / 'run.csv'
    code, out, _ = run(capsys, 'simulate', '--duration', '0.5', '--dt', '0.001',
                       '--initial-angle-deg', '30', '--torque', 'sine:2.5,1', '--csv', str(out_csv))
    assert code == 0 and 'simulated 500 RK4 steps' in out
    rows = list(csv.DictReader(out_csv.open()))
    assert len(rows) == 501
    assert {'t', 'crank_angle_rad', 'crank_speed_rad_s', 'energy_j'} <= set(rows[0])
    assert float(rows[0]['crank_angle_rad']) == pytest.approx(0.5235987756, rel=1e-8)
    assert float(rows[-1]['t']) == pytest.approx(0.5)


def test_optimize_writes_a_loadable_feasible_design(capsys, tmp_path):
    target = tmp_path / 'design.yaml'
    code, out, _ = run(capsys, 'optimize', '--flexion-deg', '28', '--extension-deg', '38',
                       '--starts', '4', '--out', str(target))
    assert code == 0 and out.startswith('FEASIBLE')
    design = load_config(target)
    from swingboard_dynamics import Linkage
    import math
    linkage = Linkage(design)
    low, high = linkage.board_angle_limits()
    assert math.degrees(high) == pytest.approx(28.0, abs=0.06)
    assert math.degrees(-low) == pytest.approx(38.0, abs=1e-6)
    assert target.read_text().startswith('# swingboard-analyze optimize')


def test_optimize_reports_infeasible_targets(capsys, tmp_path):
    target = tmp_path / 'design.yaml'
    code, out, _ = run(capsys, 'optimize', '--flexion-deg', '80', '--extension-deg', '80',
                       '--starts', '3', '--out', str(target))
    assert code == 3 and out.startswith('INFEASIBLE') and 'violated:' in out
    assert not target.exists()


def test_paper_marks_each_claim(capsys):
    code, out, _ = run(capsys, 'paper', '--json')
    assert code == 0
    claims = {c['topic']: c for c in json.loads(out)}
    assert claims['board swing']['status'] == 'inconsistent'
    assert claims['Grashof']['status'] == 'consistent'
    assert claims['safety factor A']['status'] == 'inconsistent'
    assert claims['safety factor D']['status'] == 'consistent'
    assert claims['peak crank torque']['status'] == 'depends on masses'
    assert all(c['reason'] for c in claims.values())


def bad_design(tmp_path, **links):
    data = yaml.safe_load(pathlib.Path(SHIPPED).read_text())
    data['links'].update(links)
    path = tmp_path / ('bad_' + '_'.join(sorted(links)) + '.yaml')
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.parametrize('argv, message', [
    (['analyze', '--config', '/nonexistent/design.yaml'], 'cannot read design file'),
    (['analyze', '--config', '{negative}'], 'links.crank must be > 0'),
    (['analyze', '--config', '{non_closing}'], 'cannot close'),
    (['analyze', '--config', '{material}'], "unknown material 'unobtainium'"),
    (['simulate', '--duration', '1', '--torque', 'square:3'], '--torque must be'),
    (['simulate', '--duration', '1', '--dt', '-0.001'], 'must be positive'),
    (['simulate', '--duration', 'long'], "invalid float value: 'long'"),
    (['optimize', '--flexion-deg', '-5', '--extension-deg', '30'], 'must be positive'),
    (['frobnicate'], 'invalid choice'),
    ([], 'required'),
])
def test_bad_input_gives_one_error_line(capsys, tmp_path, argv, message):
    paths = {'negative': bad_design(tmp_path, crank=-0.1),
             'non_closing': bad_design(tmp_path, ground=3.0),
             'material': None}
    data = yaml.safe_load(pathlib.Path(SHIPPED).read_text())
    data['mass_model']['links']['rocker']['material'] = 'unobtainium'
    (tmp_path / 'material.yaml').write_text(yaml.safe_dump(data))
    paths['material'] = str(tmp_path / 'material.yaml')
    argv = [a.format(**paths) if a.startswith('{') else a for a in argv]
    code, out, err = run(capsys, *argv)
    assert code not in (0, None)
    assert message in err
    assert err.count('\n') == 1 and err.startswith('swingboard-analyze: error: ')
    assert 'Traceback' not in err + out


def test_console_entry_exits_non_zero_without_traceback(tmp_path):
    result = subprocess.run([sys.executable, '-m', 'swingboard_dynamics.cli', 'analyze',
                             '--config', bad_design(tmp_path, ground=3.0)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 1
    assert result.stderr.count('\n') == 1 and 'cannot close' in result.stderr
    assert 'Traceback' not in result.stderr
