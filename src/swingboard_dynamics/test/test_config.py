"""Design files: shipped defaults, round trip, and one clear ConfigError per bad input."""

import math
import pathlib

import pytest
import yaml

from swingboard_dynamics import (ConfigError, Linkage, PatientLoad, config_from_dict,
                                 config_to_dict, default_config, load_config, save_config)

REPO = pathlib.Path(__file__).resolve().parents[3]
SHIPPED = REPO / 'config' / 'linkage.yaml'
INITIAL = REPO / 'config' / 'linkage_initial.yaml'


def test_shipped_file_equals_default_config():
    assert load_config(SHIPPED) == default_config()
    config = default_config()
    assert (config.crank, config.coupler, config.rocker, config.ground) == (0.122, 0.326, 0.285, 0.375)
    assert config.load == PatientLoad(4.5, 0.40, 0.0, 0.02)
    assert config.links['rocker'].material.name == 'aluminium_6061_t6'
    assert config.board_neutral_rocker_angle is None  # mid-swing


def test_initial_design_loads():
    config = load_config(INITIAL)
    assert (config.crank, config.coupler, config.rocker, config.ground) == (0.15, 0.4, 0.35, 0.5)
    assert Linkage(config).grashof_class == 'crank-rocker'


def assert_same_design(first, second):
    """Equal designs up to float rounding of the degree/radian conversions."""
    def flat(value, prefix=''):
        if isinstance(value, dict):
            return {k: v for key, item in value.items() for k, v in flat(item, f'{prefix}.{key}').items()}
        return {prefix: value}
    a, b = flat(config_to_dict(first)), flat(config_to_dict(second))
    assert a.keys() == b.keys()
    for key in a:
        if isinstance(a[key], float):
            assert a[key] == pytest.approx(b[key], rel=1e-12, abs=1e-12), key
        else:
            assert a[key] == b[key], key


def test_round_trip_through_yaml(tmp_path):
    config = config_from_dict({
        'links': {'crank': 0.1, 'coupler': 0.3, 'rocker': 0.25, 'ground': 0.33,
                  'board_extension': 0.1},
        'ground_angle_deg': 12.0, 'board_neutral_rocker_angle_deg': 110.0,
        'mass_model': {'counterweight': {'mass': 1.2, 'distance': 0.08, 'angle_deg': 170.0},
                       'links': {'coupler': {'material': 'aluminium_5052_h32', 'diameter': 0.012,
                                             'inner_diameter': 0.008, 'mass': 0.2,
                                             'centre_of_mass': [0.15, 0.0], 'inertia': 0.002}},
                       'spring': {'stiffness': 1.5, 'free_rocker_angle_deg': 100.0}}})
    assert_same_design(config_from_dict(config_to_dict(config)), config)
    path = tmp_path / 'design.yaml'
    save_config(config, path, header='written by a test')
    assert path.read_text().startswith('# written by a test\n')
    loaded = load_config(path)
    assert_same_design(loaded, config)
    assert loaded.counterweight.mass == 1.2
    assert math.degrees(loaded.ground_angle) == pytest.approx(12.0)


def write(tmp_path, data):
    path = tmp_path / 'bad.yaml'
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return path


GOOD_LINKS = {'crank': 0.122, 'coupler': 0.326, 'rocker': 0.285, 'ground': 0.375,
              'board_extension': 0.2}


@pytest.mark.parametrize('data, message', [
    ({}, 'missing key links'),
    ({'links': {k: v for k, v in GOOD_LINKS.items() if k != 'crank'}}, 'missing key links.crank'),
    ({'links': dict(GOOD_LINKS, coupler=-0.3)}, 'links.coupler must be > 0'),
    ({'links': dict(GOOD_LINKS, rocker='long')}, 'links.rocker must be a finite number'),
    ({'links': GOOD_LINKS, 'colour': 'red'}, 'unknown key colour'),
    ({'links': GOOD_LINKS, 'assembly': 'sideways'}, 'assembly must be'),
    ({'links': GOOD_LINKS, 'mass_model': {'links': {'crank': {'material': 'cheese',
                                                              'diameter': 0.01}}}},
     "unknown material 'cheese'"),
    ({'links': GOOD_LINKS, 'mass_model': {'reducer': {'efficiency': 1.2}}}, 'efficiency'),
    ({'links': GOOD_LINKS, 'mass_model': {'load': {'mass': -1.0}}}, 'mass_model.load.mass must be >= 0'),
    ({'links': GOOD_LINKS, 'mass_model': {'damping': {'E': 1.0}}}, 'unknown key mass_model.damping.E'),
    ({'links': GOOD_LINKS, 'crank_speed_rad_s': float('nan')}, 'crank_speed_rad_s must be a finite'),
    ('links: [1, 2', 'invalid YAML'),
    ('- just a list', 'design must be a mapping'),
])
def test_bad_design_files_raise_one_clear_error(tmp_path, data, message):
    path = write(tmp_path, data)
    with pytest.raises(ConfigError, match=message) as caught:
        load_config(path)
    assert str(path) in str(caught.value)
    assert '\n' not in str(caught.value)


def test_missing_file_and_non_closing_linkage(tmp_path):
    with pytest.raises(ConfigError, match='cannot read design file'):
        load_config(tmp_path / 'nope.yaml')
    config = load_config(write(tmp_path, {'links': dict(GOOD_LINKS, ground=2.0)}))
    with pytest.raises(ConfigError, match='cannot close'):
        Linkage(config)


def test_patient_load_validation():
    with pytest.raises(ConfigError):
        PatientLoad(-1.0, 0.3)
    with pytest.raises(ConfigError):
        PatientLoad(1.0, float('inf'))
    assert PatientLoad(2.0, 0.3, 0.1, 0.05).parameters() == pytest.approx((0.05 + 2.0 * 0.1, 0.6, 0.2))
