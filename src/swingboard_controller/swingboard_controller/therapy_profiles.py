"""Therapy settings of the trajectory generator: the head and arm profiles and therapist presets (no rclpy).

Every setting is a ROS parameter of the trajectory_generator node (see docs/trajectory.md). This
module holds their table (type, range, units, meaning, when a change applies), the two profiles'
defaults and the loading of preset YAML files, so a preset is checked with the same rules as a
``ros2 param set``.

Conventions: angles in degrees only in names ending ``_deg``; the flexion end is at board angle
``+flexion_deg``, the extension end at ``-extension_deg`` (board angle from neutral, + = flexion).
"""
from __future__ import annotations

import math
import os
import pathlib
import stat
from dataclasses import dataclass, fields, replace

import yaml

from .motion_profile import MotionLimits

NODE_NAME = "trajectory_generator"

# When a change of a setting takes effect.
LIVE_NEXT_CYCLE = "next cycle"       # speed, holds: at the next cycle boundary
LIVE_RAMP = "ramp"                   # range: the ends move by range_step_deg per cycle
SESSION_FIXED = "session-fixed"      # refused while a session runs
READ_ONLY = "read-only"              # start-up only (params file or -p)


@dataclass(frozen=True)
class SettingInfo:
    """One setting: default (type), inclusive range, unit, meaning, when a change applies."""

    default: object
    minimum: float | None
    maximum: float | None
    unit: str
    meaning: str
    applies: str
    choices: tuple[str, ...] | None = None


SETTINGS: dict[str, SettingInfo] = {
    "profile": SettingInfo("head", None, None, "", "exercise profile; setting it loads the profile's "
                           "defaults into every profile setting", SESSION_FIXED, ("head", "arm")),
    "flexion_deg": SettingInfo(28.0, 0.0, 90.0, "deg", "flexion end of the range, board angle "
                               "+flexion_deg from neutral", LIVE_RAMP),
    "extension_deg": SettingInfo(38.0, 0.0, 90.0, "deg", "extension end of the range, board angle "
                                 "-extension_deg from neutral", LIVE_RAMP),
    "rest_deg": SettingInfo(0.0, -90.0, 90.0, "deg", "rest position (board angle, + = flexion) the "
                            "session starts from and returns to", LIVE_NEXT_CYCLE),
    "speed_mode": SettingInfo("board_speed", None, None, "", "board_speed: moves run at "
                              "board_speed_deg_s; cycle_period: a cycle (moves + holds) lasts "
                              "cycle_period", SESSION_FIXED, ("board_speed", "cycle_period")),
    "board_speed_deg_s": SettingInfo(2.0, 0.1, 120.0, "deg/s", "mean board angular speed of a move "
                                     "(CPM devices: 14-230 deg/min = 0.23-3.8 deg/s)", LIVE_NEXT_CYCLE),
    "cycle_period": SettingInfo(60.0, 0.5, 7200.0, "s", "duration of one cycle including the holds "
                                "(speed_mode cycle_period)", LIVE_NEXT_CYCLE),
    "hold_flexion": SettingInfo(2.0, 0.0, 900.0, "s", "hold at the flexion end", LIVE_NEXT_CYCLE),
    "hold_extension": SettingInfo(2.0, 0.0, 900.0, "s", "hold at the extension end", LIVE_NEXT_CYCLE),
    "cycles": SettingInfo(10, 0, 1000000, "", "cycles per session; 0 = not bounded by a count",
                          SESSION_FIXED),
    "session_duration": SettingInfo(0.0, 0.0, 86400.0, "s", "session length (motion time, pauses "
                                    "excluded); 0 = not bounded by time", SESSION_FIXED),
    "warmup_start_fraction": SettingInfo(0.5, 0.05, 1.0, "", "warm-up: the first cycle's range as a "
                                         "fraction of the set range (about its middle)", SESSION_FIXED),
    "range_step_deg": SettingInfo(2.0, 0.1, 30.0, "deg", "largest change of each range end per cycle "
                                  "(warm-up, after a load reversal, range changes)", LIVE_NEXT_CYCLE),
    "reversal_range_fraction": SettingInfo(0.5, 0.05, 1.0, "", "load reversal: range fraction for the "
                                           "reduced cycles", LIVE_NEXT_CYCLE),
    "reversal_cycles": SettingInfo(3, 0, 100, "", "load reversal: cycles at the reduced range before "
                                   "widening again", LIVE_NEXT_CYCLE),
    "stop_time": SettingInfo(1.0, 0.2, 10.0, "s", "duration of the smooth stop on the path (pause, stop, "
                             "load reversal; IEC 60204-1 Category 2)", LIVE_NEXT_CYCLE),
    "range_limit_policy": SettingInfo("reject", None, None, "", "reject: a range outside the mechanism's "
                                      "reach or the envelope is refused; clamp: it is clamped into it",
                                      SESSION_FIXED, ("reject", "clamp")),
    "envelope_flexion_deg": SettingInfo(45.0, 0.0, 90.0, "deg", "installation envelope: largest flexion "
                                        "board angle any profile may reach", READ_ONLY),
    "envelope_extension_deg": SettingInfo(45.0, 0.0, 90.0, "deg", "installation envelope: largest "
                                          "extension (negative board angle) any profile may reach", READ_ONLY),
    "dead_centre_margin_deg": SettingInfo(1.0, 0.05, 10.0, "deg", "an end this close to a dead centre "
                                          "is the full swing; oscillating ranges stay this far inside",
                                          READ_ONLY),
    "max_board_point_speed": SettingInfo(1.0, 0.01, 1.0, "m/s", "limit on board point E speed", READ_ONLY),
    "max_board_point_acceleration": SettingInfo(0.5 * 9.80665, 0.01, 0.5 * 9.80665, "m/s^2",
                                                "limit on board point E acceleration (0.5 g)", READ_ONLY),
    "max_board_point_jerk": SettingInfo(100.0, 0.1, 100.0, "m/s^3", "limit on board point E jerk",
                                        READ_ONLY),
}

# The profiles: defaults of the settings that differ per body part.
PROFILES: dict[str, dict[str, object]] = {
    # Cervical flexion/extension on the head-rest board: the paper's range (28 deg / 38 deg),
    # slow CPM speed (2 deg/s = 120 deg/min), short holds.
    "head": {"flexion_deg": 28.0, "extension_deg": 38.0, "rest_deg": 0.0, "board_speed_deg_s": 2.0,
             "hold_flexion": 2.0, "hold_extension": 2.0, "warmup_start_fraction": 0.5,
             "range_step_deg": 2.0},
    # Arm-rest board (shoulder/elbow passive motion): symmetric 22 deg each way (inside the shipped
    # linkage's +/-25.9 deg reach, so it runs oscillating without clamping), a little faster
    # (3 deg/s = 180 deg/min), shorter holds, gentler warm-up start.
    "arm": {"flexion_deg": 22.0, "extension_deg": 22.0, "rest_deg": 0.0, "board_speed_deg_s": 3.0,
            "hold_flexion": 1.0, "hold_extension": 1.0, "warmup_start_fraction": 0.4,
            "range_step_deg": 2.0},
}


class PresetError(ValueError):
    """A preset file or setting value that cannot be used; the message says why, in one line."""


@dataclass(frozen=True)
class TherapySettings:
    """All settings, as the node's parameters hold them (degrees in ``*_deg``, seconds)."""

    profile: str = "head"
    flexion_deg: float = 28.0
    extension_deg: float = 38.0
    rest_deg: float = 0.0
    speed_mode: str = "board_speed"
    board_speed_deg_s: float = 2.0
    cycle_period: float = 60.0
    hold_flexion: float = 2.0
    hold_extension: float = 2.0
    cycles: int = 10
    session_duration: float = 0.0
    warmup_start_fraction: float = 0.5
    range_step_deg: float = 2.0
    reversal_range_fraction: float = 0.5
    reversal_cycles: int = 3
    stop_time: float = 1.0
    range_limit_policy: str = "reject"
    envelope_flexion_deg: float = 45.0
    envelope_extension_deg: float = 45.0
    dead_centre_margin_deg: float = 1.0
    max_board_point_speed: float = 1.0
    max_board_point_acceleration: float = 0.5 * 9.80665
    max_board_point_jerk: float = 100.0

    # SI views (rad, rad/s) the planner uses.
    @property
    def flexion_end(self) -> float:
        return math.radians(self.flexion_deg)

    @property
    def extension_end(self) -> float:
        return -math.radians(self.extension_deg)

    @property
    def rest_angle(self) -> float:
        return math.radians(self.rest_deg)

    @property
    def board_speed(self) -> float:
        return math.radians(self.board_speed_deg_s)

    @property
    def range_step(self) -> float:
        return math.radians(self.range_step_deg)

    @property
    def envelope(self) -> tuple[float, float]:
        return -math.radians(self.envelope_extension_deg), math.radians(self.envelope_flexion_deg)

    @property
    def dead_centre_margin(self) -> float:
        return math.radians(self.dead_centre_margin_deg)

    @property
    def limits(self) -> MotionLimits:
        return MotionLimits(self.max_board_point_speed, self.max_board_point_acceleration,
                            self.max_board_point_jerk)

    def as_dict(self) -> dict[str, object]:
        return {field.name: getattr(self, field.name) for field in fields(self)}

    def updated(self, values: dict[str, object]) -> "TherapySettings":
        """A copy with ``values`` checked and applied; PresetError names the first bad one."""
        return replace(self, **{name: check_value(name, value) for name, value in values.items()})


def for_profile(profile: str, base: TherapySettings | None = None) -> TherapySettings:
    """The settings with ``profile``'s defaults applied (on ``base``, else the built-in defaults)."""
    if profile not in PROFILES:
        raise PresetError(f"unknown profile {profile!r}: one of {', '.join(PROFILES)}")
    return (base or TherapySettings()).updated({"profile": profile, **PROFILES[profile]})


def check_value(name: str, value):
    """``value`` converted to the setting's type and checked against its range/choices."""
    info = SETTINGS.get(name)
    if info is None:
        raise PresetError(f"unknown setting {name!r}")
    kind = type(info.default)
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if type(value) is not kind:
        raise PresetError(f"{name} must be a {kind.__name__}, got {value!r}")
    if info.choices and value not in info.choices:
        raise PresetError(f"{name}={value!r} is not one of {', '.join(info.choices)}")
    if isinstance(value, float) and not math.isfinite(value):
        raise PresetError(f"{name}={value!r} is not a finite number")
    if info.minimum is not None and value < info.minimum:
        raise PresetError(f"{name}={value!r} is below its minimum {info.minimum:g} {info.unit}".rstrip())
    if info.maximum is not None and value > info.maximum:
        raise PresetError(f"{name}={value!r} is above its maximum {info.maximum:g} {info.unit}".rstrip())
    return value


PRESET_MAX_BYTES = 64 * 1024


def read_preset_text(path: pathlib.Path, max_bytes: int = PRESET_MAX_BYTES) -> str:
    """The text of a preset file: a regular file of at most ``max_bytes``, UTF-8; PresetError otherwise.

    Opened without blocking (a FIFO or device never hangs the caller) and checked on the open
    descriptor (no swap between check and read); a FIFO, device, directory or socket, a file
    too large, or bytes that are not UTF-8 (a binary file) are refused with one line.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as error:
        raise PresetError(f"cannot read preset {path}: {error.strerror}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise PresetError(f"preset {path} is not a regular file ({_file_kind(info.st_mode)})")
        if info.st_size > max_bytes:
            raise PresetError(f"preset {path} is {info.st_size} bytes, more than the {max_bytes} a preset may have")
        data = os.read(fd, max_bytes + 1)
    except OSError as error:
        raise PresetError(f"cannot read preset {path}: {error.strerror}") from None
    finally:
        os.close(fd)
    if len(data) > max_bytes:
        raise PresetError(f"preset {path} is more than the {max_bytes} bytes a preset may have")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise PresetError(f"preset {path} is not UTF-8 text (byte {error.start}): not a preset file") from None
    if "\x00" in text:
        raise PresetError(f"preset {path} contains NUL bytes: not a preset file")
    return text


def _file_kind(mode: int) -> str:
    for test, kind in ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return kind
    return "not a regular file"


def load_preset(path: str | pathlib.Path) -> dict[str, object]:
    """Read a therapist preset: a ROS params file for the trajectory_generator node.

    Only therapy settings that are not read-only may appear (a preset cannot widen the envelope
    or the limits). Returns ``{setting: value}``, every value checked; PresetError otherwise.
    """
    path = pathlib.Path(path)
    try:
        document = yaml.safe_load(read_preset_text(path))
    except yaml.YAMLError as error:
        raise PresetError(f"preset {path} is not valid YAML: {str(error).splitlines()[0]}") from None
    try:
        values = document[NODE_NAME]["ros__parameters"]
    except (TypeError, KeyError):
        raise PresetError(f"preset {path} has no '{NODE_NAME}: ros__parameters:' section") from None
    if not isinstance(values, dict):
        raise PresetError(f"preset {path}: ros__parameters must be a mapping")
    checked = {}
    for name, value in values.items():
        info = SETTINGS.get(name)
        if info is None:
            raise PresetError(f"preset {path}: unknown setting {name!r}")
        if info.applies == READ_ONLY:
            raise PresetError(f"preset {path}: {name} is read-only (installation setting), "
                              f"a preset cannot change it")
        try:
            checked[name] = check_value(name, value)
        except PresetError as error:
            raise PresetError(f"preset {path}: {error}") from None
    return checked
