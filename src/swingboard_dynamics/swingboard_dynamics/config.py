"""Design configuration of the swing-board linkage: geometry and mass model, loaded from YAML.

A design file (``config/linkage.yaml``) holds the link lengths, the ground inclination, the
assembly branch, the nominal crank speed and a ``mass_model`` section. Every key is checked;
any bad value raises :class:`ConfigError` with one message naming the key. The defaults of
every optional key are the ones in :data:`DEFAULTS` (documented in docs/dynamics.md).
"""

import copy
import dataclasses
import math
from dataclasses import dataclass, field

import yaml

from .materials import MATERIALS, Material

JOINTS = ('A', 'B', 'C', 'D')
LINKS = ('crank', 'coupler', 'rocker')
NEUTRAL_MID_SWING = 'mid_swing'


class ConfigError(ValueError):
    """A design file or value is invalid; the message names the offending key."""


@dataclass(frozen=True)
class PatientLoad:
    """The patient's head or limb resting on the board, modelled as a rigid body on the rocker.

    Attributes
    ----------
    mass : float
        kg.
    distance : float
        Centre of mass along the rocker line from D towards C (and E), m.
    offset : float
        Centre of mass perpendicular to the rocker line, m, + to the left of D->C.
    inertia : float
        Moment of inertia about its own centre of mass, kg m^2.
    """

    mass: float
    distance: float
    offset: float = 0.0
    inertia: float = 0.0

    def __post_init__(self):
        for name in ('mass', 'distance', 'offset', 'inertia'):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f'load.{name} must be a finite number (got {value!r})')
        if self.mass < 0.0 or self.inertia < 0.0:
            raise ConfigError('load mass and inertia must be >= 0')

    def parameters(self):
        """Load parameter vector theta of :meth:`LinkageDynamics.load_regressor`.

        Returns
        -------
        tuple of float
            (J_D, m*distance, m*offset): inertia about the rocker pivot D (kg m^2) and the two
            first moments of mass in the rocker frame (kg m).
        """
        m = self.mass
        return (self.inertia + m * (self.distance ** 2 + self.offset ** 2),
                m * self.distance, m * self.offset)


@dataclass(frozen=True)
class LinkBody:
    """One link: a round rod (solid or tube) of a material, optionally with explicit mass data.

    The rod spans the link's pin-to-pin length (the rocker spans D to E). ``mass``,
    ``centre_of_mass`` (along, perpendicular; m, in the link frame) and ``inertia`` (about the
    centre of mass, kg m^2) override the rod's values when given; material and diameter are
    always needed for the stress analysis.
    """

    material: Material
    diameter: float
    inner_diameter: float = 0.0
    mass: float = None
    centre_of_mass: tuple = None
    inertia: float = None

    @property
    def area(self):
        """Cross-section area, m^2."""
        return math.pi / 4.0 * (self.diameter ** 2 - self.inner_diameter ** 2)

    @property
    def second_moment(self):
        """Second moment of area about a diameter, m^4."""
        return math.pi / 64.0 * (self.diameter ** 4 - self.inner_diameter ** 4)

    @property
    def polar_moment(self):
        """Polar second moment of area, m^4."""
        return 2.0 * self.second_moment

    def mass_properties(self, length):
        """(mass kg, centre of mass (along, perp) m, inertia about the centre of mass kg m^2)."""
        rod_mass = self.material.density * self.area * length
        mass = rod_mass if self.mass is None else self.mass
        com = (length / 2.0, 0.0) if self.centre_of_mass is None else self.centre_of_mass
        if self.inertia is not None:
            inertia = self.inertia
        else:
            radius_sq = (self.diameter ** 2 + self.inner_diameter ** 2) / 4.0
            inertia = mass * (length ** 2 / 12.0 + radius_sq / 4.0)
        return mass, com, inertia


@dataclass(frozen=True)
class Attachment:
    """A rigid body fixed to the rocker (board, counterweight): mass, position in the rocker
    frame (distance along D->C, offset to the left), inertia about its own centre of mass."""

    mass: float
    distance: float
    offset: float = 0.0
    inertia: float = 0.0


@dataclass(frozen=True)
class Motor:
    """Servo motor (motor-shaft side). Torques N m, inertia kg m^2, speed rad/s, power W."""

    rotor_inertia: float
    rated_torque: float
    peak_torque: float
    max_speed: float
    rated_power: float


@dataclass(frozen=True)
class Reducer:
    """Gear reducer between motor and crank.

    ``inertia`` is the reducer's inertia at its input (motor) shaft; ``viscous_friction``
    (N m s/rad) and ``coulomb_friction`` (N m, the no-load running torque) are at the input
    shaft too and are reflected to the crank by ratio^2 and ratio. ``efficiency`` is used for
    motor sizing (crank torque -> motor torque), not inside the dynamics.
    """

    ratio: float
    efficiency: float
    inertia: float
    viscous_friction: float
    coulomb_friction: float


@dataclass(frozen=True)
class Spring:
    """Torsional spring at D: torque -stiffness * (rocker_angle - free_rocker_angle).

    ``free_rocker_angle`` (rad) ``None`` means the board neutral.
    """

    stiffness: float
    free_rocker_angle: float = None


@dataclass(frozen=True)
class LinkageConfig:
    """A complete design: geometry (m, rad) and mass model. See docs/dynamics.md."""

    crank: float
    coupler: float
    rocker: float
    ground: float
    board_extension: float
    ground_angle: float
    assembly: str
    crank_speed: float
    board_neutral_rocker_angle: float  # rad, None = mid-swing of the mechanism
    gravity: float
    links: dict
    board: Attachment
    load: PatientLoad
    counterweight: Attachment
    motor: Motor
    reducer: Reducer
    damping: dict
    coulomb: dict
    friction_velocity_epsilon: float
    spring: Spring
    source: str = field(default='<defaults>', compare=False)

    def with_lengths(self, **lengths):
        """A copy with other link lengths / ground angle (keyword names as the attributes)."""
        return dataclasses.replace(self, **lengths)


# The paper's optimized lengths (section 3.1) and its stated board extension CE (section 2.1).
DEFAULT_LINKS = {'crank': 0.122, 'coupler': 0.326, 'rocker': 0.285, 'ground': 0.375,
                 'board_extension': 0.200}

DEFAULTS = {
    'ground_angle_deg': 0.0,
    'assembly': 'open',
    'crank_speed_rad_s': 2.0,
    'board_neutral_rocker_angle_deg': NEUTRAL_MID_SWING,
    'gravity_m_s2': 9.80665,
    'mass_model': {
        'links': {name: {'material': 'aluminium_6061_t6', 'diameter': 0.010} for name in LINKS},
        'board': {'mass': 1.5, 'distance': 0.385, 'offset': 0.0, 'inertia': 0.012},
        'load': {'mass': 4.5, 'distance': 0.40, 'offset': 0.0, 'inertia': 0.02},
        'counterweight': {'mass': 0.0, 'distance': 0.10, 'angle_deg': 180.0},
        'motor': {'rotor_inertia': 1.0e-4, 'rated_torque': 1.27, 'peak_torque': 3.8,
                  'max_speed_rpm': 3000.0, 'rated_power_w': 400.0},
        'reducer': {'ratio': 10.0, 'efficiency': 0.9, 'inertia': 0.2e-4,
                    'viscous_friction': 1.0e-4, 'coulomb_friction': 0.02},
        'damping': {'A': 0.02, 'B': 0.02, 'C': 0.02, 'D': 0.02},
        'coulomb': {'A': 0.01, 'B': 0.01, 'C': 0.01, 'D': 0.01},
        'friction_velocity_epsilon': 0.05,
        'spring': {'stiffness': 0.0, 'free_rocker_angle_deg': None},
    },
}


# Plausibility bounds of every numeric configuration value: (low, high, unit), by key path
# (``*`` stands for any link or joint name). Beyond them the model is not a bed any more and
# floating point goes with it (a 1e150 m link squares to inf, a 1e-160 m one underflows).
PLAUSIBLE = {
    'links.*': (1e-3, 10.0, 'm'),
    'links.board_extension': (0.0, 10.0, 'm'),
    'ground_angle_deg': (-360.0, 360.0, 'deg'),
    'crank_speed_rad_s': (1e-3, 100.0, 'rad/s'),
    'board_neutral_rocker_angle_deg': (-360.0, 360.0, 'deg'),
    'gravity_m_s2': (0.0, 100.0, 'm/s^2'),
    'mass_model.links.*.diameter': (1e-4, 1.0, 'm'),
    'mass_model.links.*.inner_diameter': (0.0, 1.0, 'm'),
    'mass_model.links.*.mass': (0.0, 1e3, 'kg'),
    'mass_model.links.*.inertia': (0.0, 1e3, 'kg m^2'),
    'mass_model.*.mass': (0.0, 1e3, 'kg'),            # board, load, counterweight
    'mass_model.*.distance': (-10.0, 10.0, 'm'),
    'mass_model.*.offset': (-10.0, 10.0, 'm'),
    'mass_model.*.inertia': (0.0, 1e3, 'kg m^2'),
    'mass_model.counterweight.angle_deg': (-360.0, 360.0, 'deg'),
    'mass_model.motor.rotor_inertia': (0.0, 10.0, 'kg m^2'),
    'mass_model.motor.rated_torque': (0.0, 1e4, 'N m'),
    'mass_model.motor.peak_torque': (0.0, 1e4, 'N m'),
    'mass_model.motor.max_speed_rpm': (0.0, 1e5, 'rpm'),
    'mass_model.motor.rated_power_w': (0.0, 1e7, 'W'),
    'mass_model.reducer.ratio': (1e-2, 1e4, ''),
    'mass_model.reducer.efficiency': (0.0, 1.0, ''),
    'mass_model.reducer.inertia': (0.0, 10.0, 'kg m^2'),
    'mass_model.reducer.viscous_friction': (0.0, 1e3, 'N m s/rad'),
    'mass_model.reducer.coulomb_friction': (0.0, 1e3, 'N m'),
    'mass_model.damping.*': (0.0, 1e4, 'N m s/rad'),
    'mass_model.coulomb.*': (0.0, 1e4, 'N m'),
    'mass_model.friction_velocity_epsilon': (1e-9, 100.0, 'rad/s'),
    'mass_model.spring.stiffness': (0.0, 1e7, 'N m/rad'),
    'mass_model.spring.free_rocker_angle_deg': (-360.0, 360.0, 'deg'),
}
MAX_CENTRE_OF_MASS = 10.0  # m, |along| and |perpendicular| of a link's explicit centre of mass


def plausible_bounds(key):
    """(low, high, unit) of a configuration key path such as ``mass_model.links.crank.mass``."""
    parts = key.split('.')
    candidates = [key]
    if len(parts) >= 3 and parts[:2] == ['mass_model', 'links']:
        candidates.append('.'.join(parts[:2] + ['*'] + parts[3:]))
    if len(parts) == 2 and parts[0] == 'links':
        candidates.append('links.*')
    if len(parts) == 3 and parts[0] == 'mass_model':
        candidates.append('.'.join([parts[0], parts[1], '*']))
        candidates.append('.'.join([parts[0], '*', parts[2]]))
    for candidate in candidates:
        if candidate in PLAUSIBLE:
            return PLAUSIBLE[candidate]
    raise AssertionError(f'no plausibility bounds for configuration key {key}')


class _Reader:
    """Typed access to one mapping of the design file with key paths in error messages."""

    def __init__(self, data, path, defaults=None):
        if not isinstance(data, dict):
            raise ConfigError(f'{path or "design"} must be a mapping (got {type(data).__name__})')
        self.data, self.path, self.defaults = data, path, defaults or {}
        known = set(self.defaults)
        unknown = sorted(str(k) for k in data if k not in known) if self.defaults else []
        if unknown:
            raise ConfigError(f'unknown key {self._key(unknown[0])} (known: {", ".join(sorted(known))})')

    def _key(self, name):
        return f'{self.path}.{name}' if self.path else name

    def raw(self, name, required=False):
        if name in self.data:
            return self.data[name]
        if required or name not in self.defaults:
            raise ConfigError(f'missing key {self._key(name)}')
        return self.defaults[name]

    def number(self, name, minimum=None, positive=False, required=False, allow_none=False):
        """The value of ``name`` as a float, checked finite, against ``minimum`` / ``positive``
        and against the plausibility bounds of :data:`PLAUSIBLE` (message with the unit)."""
        value = self.raw(name, required)
        if value is None and allow_none:
            return None
        low, high, unit = plausible_bounds(self._key(name))
        shown = f' {unit}' if unit else ''
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ConfigError(f'{self._key(name)} must be a finite number{shown} (got {value!r})')
        if positive and value <= 0.0:
            raise ConfigError(f'{self._key(name)} must be > 0{shown} (got {value!r})')
        if minimum is not None and value < minimum:
            raise ConfigError(f'{self._key(name)} must be >= {minimum}{shown} (got {value!r})')
        if not low <= value <= high:
            raise ConfigError(f'{self._key(name)} = {value!r}{shown} is outside the plausible '
                              f'range [{low:g}, {high:g}]{shown} of a rehabilitation bed')
        return float(value)

    def section(self, name, defaults=None):
        value = self.raw(name)
        return _Reader(value if value is not None else {}, self._key(name),
                       defaults if defaults is not None else self.defaults.get(name))


def _link_body(reader, name):
    r = reader.section(name, {'material': None, 'diameter': None, 'inner_diameter': 0.0,
                              'mass': None, 'centre_of_mass': None, 'inertia': None})
    material_name = r.raw('material', required=True)
    if material_name not in MATERIALS:
        raise ConfigError(f'{r._key("material")}: unknown material {material_name!r} '
                          f'(known: {", ".join(sorted(MATERIALS))})')
    diameter = r.number('diameter', positive=True, required=True)
    inner = r.number('inner_diameter', minimum=0.0)
    if inner >= diameter:
        raise ConfigError(f'{r._key("inner_diameter")} must be smaller than the diameter')
    com = r.raw('centre_of_mass')
    if com is not None:
        if (not isinstance(com, (list, tuple)) or len(com) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                           and math.isfinite(v) for v in com)):
            raise ConfigError(f'{r._key("centre_of_mass")} must be [along, perpendicular] in m')
        if max(abs(v) for v in com) > MAX_CENTRE_OF_MASS:
            raise ConfigError(f'{r._key("centre_of_mass")} = {com!r} m is outside the plausible '
                              f'range [-{MAX_CENTRE_OF_MASS:g}, {MAX_CENTRE_OF_MASS:g}] m')
        com = (float(com[0]), float(com[1]))
    return LinkBody(MATERIALS[material_name], diameter, inner,
                    r.number('mass', minimum=0.0, allow_none=True), com,
                    r.number('inertia', minimum=0.0, allow_none=True))


def _attachment(reader, name, with_angle=False):
    r = reader.section(name)
    mass = r.number('mass', minimum=0.0)
    distance = r.number('distance')
    if with_angle:
        angle = math.radians(r.number('angle_deg'))
        return Attachment(mass, distance * math.cos(angle), distance * math.sin(angle), 0.0)
    return Attachment(mass, distance, r.number('offset'), r.number('inertia', minimum=0.0))


def _joint_values(reader, name):
    r = reader.section(name)
    return {joint: r.number(joint, minimum=0.0) for joint in JOINTS}


def config_from_dict(data, source='<dict>'):
    """Build a :class:`LinkageConfig` from a parsed design mapping; raises :class:`ConfigError`."""
    top_defaults = dict(DEFAULTS, links=None)
    top = _Reader(data, '', top_defaults)
    links = _Reader(top.raw('links', required=True), 'links',
                    {k: None for k in ('crank', 'coupler', 'rocker', 'ground', 'board_extension')})
    lengths = {k: links.number(k, positive=True, required=True)
               for k in ('crank', 'coupler', 'rocker', 'ground')}
    lengths['board_extension'] = links.number('board_extension', minimum=0.0, required=True)
    assembly = top.raw('assembly')
    if assembly not in ('open', 'crossed'):
        raise ConfigError(f'assembly must be "open" or "crossed" (got {assembly!r})')
    neutral = top.raw('board_neutral_rocker_angle_deg')
    if neutral != NEUTRAL_MID_SWING:
        neutral = math.radians(top.number('board_neutral_rocker_angle_deg'))
    else:
        neutral = None
    mm = top.section('mass_model')
    link_reader = mm.section('links')
    bodies = {name: _link_body(link_reader, name) for name in LINKS}
    load_reader = mm.section('load')
    load = None
    if load_reader.number('mass', minimum=0.0) > 0.0:
        load = PatientLoad(load_reader.number('mass'), load_reader.number('distance'),
                           load_reader.number('offset'), load_reader.number('inertia', minimum=0.0))
    motor_r = mm.section('motor')
    motor = Motor(motor_r.number('rotor_inertia', minimum=0.0),
                  motor_r.number('rated_torque', positive=True),
                  motor_r.number('peak_torque', positive=True),
                  motor_r.number('max_speed_rpm', positive=True) * 2.0 * math.pi / 60.0,
                  motor_r.number('rated_power_w', positive=True))
    if motor.peak_torque < motor.rated_torque:
        raise ConfigError('mass_model.motor.peak_torque must be >= rated_torque')
    red_r = mm.section('reducer')
    reducer = Reducer(red_r.number('ratio', positive=True), red_r.number('efficiency', positive=True),
                      red_r.number('inertia', minimum=0.0),
                      red_r.number('viscous_friction', minimum=0.0),
                      red_r.number('coulomb_friction', minimum=0.0))
    if reducer.efficiency > 1.0:
        raise ConfigError('mass_model.reducer.efficiency must be <= 1')
    spring_r = mm.section('spring')
    free = spring_r.number('free_rocker_angle_deg', allow_none=True)
    spring = Spring(spring_r.number('stiffness', minimum=0.0),
                    None if free is None else math.radians(free))
    return LinkageConfig(
        ground_angle=math.radians(top.number('ground_angle_deg')),
        assembly=assembly,
        crank_speed=top.number('crank_speed_rad_s', positive=True),
        board_neutral_rocker_angle=neutral,
        gravity=top.number('gravity_m_s2', minimum=0.0),
        links=bodies,
        board=_attachment(mm, 'board'),
        load=load,
        counterweight=_attachment(mm, 'counterweight', with_angle=True),
        motor=motor,
        reducer=reducer,
        damping=_joint_values(mm, 'damping'),
        coulomb=_joint_values(mm, 'coulomb'),
        friction_velocity_epsilon=mm.number('friction_velocity_epsilon', positive=True),
        spring=spring,
        source=source,
        **lengths)


def load_config(path):
    """Load and validate a design YAML file.

    Raises
    ------
    ConfigError
        One clear message for a missing/unreadable file, bad YAML or any invalid value.
    """
    try:
        with open(path, encoding='utf-8') as stream:
            data = yaml.safe_load(stream)
    except OSError as error:
        raise ConfigError(f'cannot read design file {path}: {error.strerror}') from None
    except yaml.YAMLError as error:
        raise ConfigError(f'{path}: invalid YAML ({str(error).splitlines()[0]})') from None
    try:
        return config_from_dict(data, source=str(path))
    except ConfigError as error:
        raise ConfigError(f'{path}: {error}') from None


def default_config():
    """The shipped default design (config/linkage.yaml states the same values; a test checks)."""
    return config_from_dict({'links': dict(DEFAULT_LINKS)}, source='<defaults>')


def config_to_dict(config):
    """The design as a YAML-ready mapping (inverse of :func:`config_from_dict`)."""
    def link(body):
        entry = {'material': body.material.name, 'diameter': body.diameter}
        if body.inner_diameter:
            entry['inner_diameter'] = body.inner_diameter
        if body.mass is not None:
            entry['mass'] = body.mass
        if body.centre_of_mass is not None:
            entry['centre_of_mass'] = list(body.centre_of_mass)
        if body.inertia is not None:
            entry['inertia'] = body.inertia
        return entry

    cw = config.counterweight
    load = config.load or PatientLoad(0.0, 0.0)
    neutral = (NEUTRAL_MID_SWING if config.board_neutral_rocker_angle is None
               else math.degrees(config.board_neutral_rocker_angle))
    free = config.spring.free_rocker_angle
    return {
        'links': {k: getattr(config, k) for k in ('crank', 'coupler', 'rocker', 'ground',
                                                   'board_extension')},
        'ground_angle_deg': math.degrees(config.ground_angle),
        'assembly': config.assembly,
        'crank_speed_rad_s': config.crank_speed,
        'board_neutral_rocker_angle_deg': neutral,
        'gravity_m_s2': config.gravity,
        'mass_model': {
            'links': {name: link(config.links[name]) for name in LINKS},
            'board': dataclasses.asdict(config.board),
            'load': dataclasses.asdict(load),
            'counterweight': {'mass': cw.mass, 'distance': math.hypot(cw.distance, cw.offset),
                              'angle_deg': math.degrees(math.atan2(cw.offset, cw.distance))},
            'motor': {'rotor_inertia': config.motor.rotor_inertia,
                      'rated_torque': config.motor.rated_torque,
                      'peak_torque': config.motor.peak_torque,
                      'max_speed_rpm': config.motor.max_speed * 60.0 / (2.0 * math.pi),
                      'rated_power_w': config.motor.rated_power},
            'reducer': dataclasses.asdict(config.reducer),
            'damping': dict(config.damping),
            'coulomb': dict(config.coulomb),
            'friction_velocity_epsilon': config.friction_velocity_epsilon,
            'spring': {'stiffness': config.spring.stiffness,
                       'free_rocker_angle_deg': None if free is None else math.degrees(free)},
        },
    }


def _plain(value):
    """numpy scalars -> Python numbers, recursively (for YAML)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, 'item') and not isinstance(value, (str, bytes)):
        return value.item()
    return value


def save_config(config, path, header=''):
    """Write the design as YAML (with an optional comment header)."""
    text = yaml.safe_dump(_plain(config_to_dict(config)), sort_keys=False,
                          default_flow_style=False)
    comment = ''.join(f'# {line}\n' for line in header.splitlines())
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write(comment + text)


def deep_merge(base, override):
    """Recursive dict merge (override wins); used to write variants of a design."""
    merged = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = deep_merge(merged[key], value)
        else:
            merged[key] = value
    return merged
