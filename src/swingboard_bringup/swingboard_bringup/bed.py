"""The bed's nodes and their command lines, shared by ``swingboard-session`` and ``launch/bed.launch.py``.

Plain Python (no rclpy, no launch): from the bring-up options (profile, cycles, backend, extra
params files, ``NODE:NAME:=VALUE`` overrides, live view, where the bag goes) it gives, per node,
its package, executable and ROS arguments: ``--params-file config/<node>.yaml``, the extra files,
then ``-p`` assignments (the bring-up's own, then the user's overrides, so the user's win).
``swingboard-session`` runs ``<venv>/bin/<node> --ros-args <those>``; the launch file passes the
same list as ``ros_arguments`` of a launch_ros ``Node``. One function, so both start the same bed.
"""
from __future__ import annotations

import dataclasses
import datetime
import json
import os
import pathlib

from swingboard_common import names

START_ORDER = [names.RECORDER, names.SAFETY_MONITOR, names.DRIVER, names.CONTROLLER,
               names.TRAJECTORY_GENERATOR, names.LINKAGE_STATE_PUBLISHER]
STOP_ORDER = [names.FOXGLOVE_BRIDGE, names.LINKAGE_STATE_PUBLISHER, names.TRAJECTORY_GENERATOR,
              names.CONTROLLER, names.DRIVER, names.SAFETY_MONITOR, names.RECORDER]
# The simulated bed (lockstep): the driver, the clock, ends first (after its deactivate). Simulated
# time then stands still for every node: no step goes on without a participant that is ending
# (after its wall-clock stall limit), so no watchdog trips in the shutdown and the record ends
# with a step every participant answered.
SIM_STOP_ORDER = [names.FOXGLOVE_BRIDGE, names.LINKAGE_STATE_PUBLISHER, names.DRIVER, names.TRAJECTORY_GENERATOR,
                  names.CONTROLLER, names.SAFETY_MONITOR, names.RECORDER]
OPTIONAL_NODES = [names.FOXGLOVE_BRIDGE]   # --live-view
PACKAGES = {names.RECORDER: "swingboard_recorder", names.SAFETY_MONITOR: "swingboard_controller",
            names.DRIVER: "swingboard_driver", names.CONTROLLER: "swingboard_controller",
            names.TRAJECTORY_GENERATOR: "swingboard_controller",
            names.LINKAGE_STATE_PUBLISHER: "swingboard_view", names.FOXGLOVE_BRIDGE: "swingboard_view"}
BACKENDS = ("plant", "sim_can", "socketcan")
SAFETY_KEY_NODES = (names.SAFETY_MONITOR, names.DRIVER, names.CONTROLLER, names.TRAJECTORY_GENERATOR)
PROFILES = ("head", "arm")
DEFAULT_CYCLES = 2


class BedOptionsError(ValueError):
    """An option of the bring-up that cannot be used; the message says which and why."""


@dataclasses.dataclass(frozen=True)
class NodeLaunch:
    """One node of the bed: its executable (= node name) in ``package`` and its ROS arguments."""

    name: str
    package: str
    params_files: tuple[str, ...]
    assignments: tuple[str, ...]   # NAME:=VALUE, applied after the files

    def ros_arguments(self) -> list[str]:
        """What follows ``--ros-args`` on the node's command line."""
        arguments: list[str] = []
        for path in self.params_files:
            arguments += ["--params-file", path]
        for assignment in self.assignments:
            arguments += ["-p", assignment]
        return arguments


def repo_root() -> pathlib.Path:
    """``$SWINGBOARD_ROOT`` (scripts/env.sh sets it), else the working directory."""
    return pathlib.Path(os.environ.get("SWINGBOARD_ROOT", os.getcwd()))


def default_session_id(profile: str | None, now: datetime.datetime | None = None) -> str:
    """``<local time>-<profile or 'session'>``: the run directory name of a session."""
    now = now or datetime.datetime.now()
    return now.strftime("%Y%m%d-%H%M%S") + f"-{profile or 'session'}"


def parse_overrides(entries, nodes) -> dict[str, list[str]]:
    """``NODE:NAME:=VALUE`` entries -> ``{node: ["NAME:=VALUE", ...]}``; NODE must be one of ``nodes``."""
    result: dict[str, list[str]] = {}
    for entry in entries:
        node, sep, assignment = entry.partition(":")
        if not sep or ":=" not in assignment or node not in nodes:
            raise BedOptionsError(f"--set {entry!r}: expected NODE:NAME:=VALUE with NODE one of "
                                  f"{', '.join(nodes)}")
        result.setdefault(node, []).append(assignment)
    return result


def bed_nodes(config_dir, output_directory, session_id: str, *, profile: str | None = None,
              cycles: int = DEFAULT_CYCLES, backend: str = "sim_can", params_files=(), overrides=(),
              live_view: bool = False, course_id: str | None = None,
              safety_key_file=None, realtime_factor: float = 1.0, start_at: float = -1.0) -> list[NodeLaunch]:
    """The nodes of the bed in start order, each with its parameter files and assignments.

    Parameters
    ----------
    config_dir : path
        Directory of the nodes' params YAMLs (``<node>.yaml``).
    output_directory, session_id
        Where the recorder writes the bag: ``<output_directory>/<session_id>/``.
    profile : {"head", "arm"}, optional
        Exercise profile; None keeps the params file's.
    cycles : int
        Therapy cycles of the session.
    backend : {"plant", "sim_can", "socketcan"}
        Driver backend.
    params_files : sequence of str
        Extra params files given to every node (a therapist preset, ...).
    overrides : sequence of str
        ``NODE:NAME:=VALUE`` entries.
    live_view : bool
        Also start the Foxglove bridge.
    course_id : str, optional
        The patient's course of sessions this one belongs to (the trajectory generator records it).
    safety_key_file : path, optional
        The bed's safety key (``swingboard_common.safety_auth``), given to the nodes that sign or
        check the safety heartbeat and the session status.

    realtime_factor : float
        Simulated backends: simulated s per wall-clock s the driver paces to (0 = as fast as possible).
    start_at : float
        Simulated backends: simulated time at which the session starts by itself (< 0: by the service).

    The driver may write (candump log) only into the run directory ``<output_directory>/<session_id>``.
    On the simulated backends every node but the observers (recorder, live view) runs with
    ``use_sim_time:=true`` on the driver's /clock, in lockstep (docs/architecture.md, "Timing"); the
    bed's own values in ``config/<node>.yaml`` apply unchanged.
    """
    if backend not in BACKENDS:
        raise BedOptionsError(f"backend {backend!r} is not one of {', '.join(BACKENDS)}")
    if profile not in (None, *PROFILES):
        raise BedOptionsError(f"profile {profile!r} is not one of {', '.join(PROFILES)}")
    nodes = START_ORDER + (OPTIONAL_NODES if live_view else [])
    user = parse_overrides(overrides, START_ORDER + OPTIONAL_NODES)
    config_dir = pathlib.Path(config_dir)
    own = {
        names.RECORDER: [f"output_directory:={output_directory}", f"session_id:={session_id}"],
        names.DRIVER: [f"backend:={backend}", f"run_directory:={pathlib.Path(output_directory) / session_id}"],
        names.TRAJECTORY_GENERATOR: ([f"profile:={profile}"] if profile else []) + [f"cycles:={int(cycles)}"]
        + ([f"course_id:={json.dumps(course_id)}"] if course_id else []),
    }
    if safety_key_file is not None:
        for node in SAFETY_KEY_NODES:
            own.setdefault(node, []).append(f"safety_key_file:={safety_key_file}")
    if backend != "socketcan":
        # One clock: the driver's simulated /clock, in lockstep. The recorder and the live view
        # observe on wall time (the recorder's log times are receive times; the bag's clock is the
        # recorded /clock), so the recorder records from the start of simulated time.
        own[names.DRIVER].insert(0, f"realtime_factor:={float(realtime_factor)}")
        if start_at >= 0.0:
            own[names.TRAJECTORY_GENERATOR].insert(0, f"start_at:={float(start_at)}")
        for node in nodes:
            if node not in (names.RECORDER, names.FOXGLOVE_BRIDGE):
                own.setdefault(node, []).insert(0, "use_sim_time:=true")
    return [NodeLaunch(node, PACKAGES[node], tuple([str(config_dir / f"{node}.yaml"), *params_files]),
                       tuple(own.get(node, []) + user.get(node, []))) for node in nodes]


# The launch file's arguments: name -> (default, description). Lists are ';'-separated strings.
LAUNCH_ARGUMENTS = {
    "profile": ("", "exercise profile head|arm ('' = the params file's, head)"),
    "cycles": (str(DEFAULT_CYCLES), "therapy cycles"),
    "backend": ("sim_can", "driver backend sim_can|plant|socketcan"),
    "params_file": ("", "extra params files for every node, ';'-separated (e.g. a therapist preset)"),
    "set": ("", "parameter overrides NODE:NAME:=VALUE, ';'-separated"),
    "config_dir": ("", "directory of the nodes' params YAMLs ('' = $SWINGBOARD_ROOT/config or ./config)"),
    "runs_dir": ("", "where the bag directory goes ('' = $SWINGBOARD_ROOT/runs or ./runs)"),
    "session_id": ("", "bag directory name ('' = <time>-<profile>)"),
    "course_id": ("", "the patient's course of sessions this one belongs to ('' = none)"),
    "live_view": ("false", "also start foxglove_bridge (true|false)"),
    "activate_driver": ("true", "configure and activate the driver once it is up, as swingboard-session does"),
}


def _split(value: str) -> list[str]:
    return [item.strip() for item in value.split(";") if item.strip()]


def _flag(name: str, value: str) -> bool:
    if value.strip().lower() in ("true", "1", "yes"):
        return True
    if value.strip().lower() in ("false", "0", "no", ""):
        return False
    raise BedOptionsError(f"{name}:={value!r}: expected true or false")


def launch_nodes(values: dict[str, str]) -> list[NodeLaunch]:
    """The bed's nodes from the launch file's argument values (strings, as launch gives them).

    As ``swingboard-session`` does, the run directory ``<runs_dir>/<session_id>`` gets the bed's
    safety key (created when missing), which the nodes are given.
    """
    from swingboard_common import safety_auth

    values = {name: values.get(name, default) for name, (default, _) in LAUNCH_ARGUMENTS.items()}
    root = repo_root()
    profile = values["profile"] or None
    try:
        cycles = int(values["cycles"])
    except ValueError:
        raise BedOptionsError(f"cycles:={values['cycles']!r}: expected a whole number") from None
    runs_dir = pathlib.Path(values["runs_dir"] or root / "runs")
    session_id = values["session_id"] or default_session_id(profile)
    run_dir = runs_dir / session_id
    key = run_dir / safety_auth.KEY_FILE_NAME
    if not key.exists():
        run_dir.mkdir(parents=True, exist_ok=True)
        safety_auth.create_key_file(run_dir)
    return bed_nodes(values["config_dir"] or root / "config", runs_dir, session_id, profile=profile, cycles=cycles,
                     backend=values["backend"], params_files=_split(values["params_file"]),
                     overrides=_split(values["set"]), live_view=_flag("live_view", values["live_view"]),
                     course_id=values["course_id"] or None, safety_key_file=key)


def activate_driver(values: dict[str, str]) -> bool:
    """Whether the launch file configures and activates the driver."""
    return _flag("activate_driver", values.get("activate_driver", LAUNCH_ARGUMENTS["activate_driver"][0]))
