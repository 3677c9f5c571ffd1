"""launch/bed.launch.py starts what swingboard-session starts (launch itself is not installable here:
the file runs against stand-ins of the launch / launch_ros classes that record what it builds)."""
from __future__ import annotations

import importlib.util
import pathlib
import sys
import types

import pytest

from swingboard_bringup import bed, bringup

SOURCE = pathlib.Path(__file__).resolve().parents[1] / "launch" / "bed.launch.py"


def _installed_launch_file() -> pathlib.Path:
    from ament_index_python.packages import get_package_share_directory

    return pathlib.Path(get_package_share_directory("swingboard_bringup")) / "launch" / "bed.launch.py"


def test_the_launch_file_is_installed_with_the_package():
    installed = _installed_launch_file()
    assert installed.read_text() == SOURCE.read_text()


class _Recorded:
    """A launch class stand-in: keeps its constructor arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def _stand_in_modules():
    made = {}

    def module(name, **classes):
        made[name] = types.SimpleNamespace(**classes)

    kinds = {name: type(name, (_Recorded,), {}) for name in (
        "LaunchDescription", "DeclareLaunchArgument", "EmitEvent", "OpaqueFunction", "RegisterEventHandler",
        "Node", "LifecycleNode", "OnStateTransition", "ChangeState")}

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context[self.name]

    module("launch", LaunchDescription=kinds["LaunchDescription"])
    module("launch.actions", **{k: kinds[k] for k in ("DeclareLaunchArgument", "EmitEvent", "OpaqueFunction",
                                                      "RegisterEventHandler")})
    module("launch.events", matches_action=lambda action: ("matches", action))
    module("launch.substitutions", LaunchConfiguration=LaunchConfiguration)
    module("launch_ros", )
    module("launch_ros.actions", Node=kinds["Node"], LifecycleNode=kinds["LifecycleNode"])
    module("launch_ros.event_handlers", OnStateTransition=kinds["OnStateTransition"])
    module("launch_ros.events", )
    module("launch_ros.events.lifecycle", ChangeState=kinds["ChangeState"])
    return made, kinds


def _run_launch_file(monkeypatch, values: dict[str, str]):
    """The actions bed.launch.py creates for these launch argument values (others: their defaults)."""
    made, kinds = _stand_in_modules()
    for name, module in made.items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location("bed_launch", _installed_launch_file())
    launch_file = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(launch_file)
    description = launch_file.generate_launch_description()
    (entities,) = description.args
    declared = {a.args[0]: a.kwargs["default_value"] for a in entities if isinstance(a, kinds["DeclareLaunchArgument"])}
    assert set(declared) == set(bed.LAUNCH_ARGUMENTS)
    (opaque,) = [a for a in entities if isinstance(a, kinds["OpaqueFunction"])]
    context = dict(declared, **values)
    return opaque.kwargs["function"](context), kinds


def test_launch_starts_the_nodes_of_swingboard_session_with_the_same_arguments(monkeypatch, tmp_path):
    config = pathlib.Path(__file__).resolve().parents[3] / "config"
    preset = str(config / "presets" / "head_gentle.yaml")
    cli = ["--profile", "arm", "--backend", "sim_can", "--cycles", "3", "--params-file", preset,
           "--set", "trajectory_generator:board_speed_deg_s:=4.0", "--set", "controller:torque_limit:=5.0",
           "--config-dir", str(config), "--live-view"]
    session = bringup.planned_nodes(bringup.parse_args(cli), config, tmp_path / "runs" / "s1",
                                    safety_key_file=tmp_path / "runs" / "s1" / "safety.key")
    actions, kinds = _run_launch_file(monkeypatch, {
        "profile": "arm", "backend": "sim_can", "cycles": "3", "params_file": preset,
        "set": "trajectory_generator:board_speed_deg_s:=4.0; controller:torque_limit:=5.0",
        "config_dir": str(config), "runs_dir": str(tmp_path / "runs"), "session_id": "s1", "live_view": "true"})
    nodes = [a for a in actions if isinstance(a, (kinds["Node"], kinds["LifecycleNode"]))]
    assert [(n.kwargs["package"], n.kwargs["executable"], n.kwargs["name"], n.kwargs["ros_arguments"])
            for n in nodes] == [(s.package, s.name, s.name, s.ros_arguments()) for s in session]
    # what swingboard-session runs: <venv>/bin/<node> --ros-args <the same arguments>
    assert [bringup.executable_argv(s)[2:] for s in session] == [n.kwargs["ros_arguments"] for n in nodes]
    # what ros2 launch runs: lib/<package>/<executable> of the install prefix
    for node in nodes:
        assert (pathlib.Path(sys.prefix) / "lib" / node.kwargs["package"] / node.kwargs["executable"]).exists()
    trajectory = next(n for n in nodes if n.kwargs["name"] == "trajectory_generator").kwargs["ros_arguments"]
    assert trajectory[-8:] == ["-p", "profile:=arm", "-p", "cycles:=3",
                               "-p", f"safety_key_file:={tmp_path / 'runs' / 's1' / 'safety.key'}",
                               "-p", "board_speed_deg_s:=4.0"]
    assert (tmp_path / "runs" / "s1" / "safety.key").stat().st_mode & 0o777 == 0o600   # the launch made the key
    assert "backend:=sim_can" in next(n for n in nodes if n.kwargs["name"] == "driver").kwargs["ros_arguments"]
    # the driver is a lifecycle node that is configured, then (on reaching inactive) activated
    (driver,) = [n for n in nodes if isinstance(n, kinds["LifecycleNode"])]
    assert driver.kwargs["name"] == "driver"
    events = [a for a in actions if isinstance(a, kinds["EmitEvent"])]
    handlers = [a for a in actions if isinstance(a, kinds["RegisterEventHandler"])]
    assert [e.kwargs["event"].kwargs["transition_id"] for e in events] == [1]   # configure
    (handler,) = handlers
    on_inactive = handler.args[0]
    assert on_inactive.kwargs["goal_state"] == "inactive" and on_inactive.kwargs["target_lifecycle_node"] is driver
    assert on_inactive.kwargs["entities"][0].kwargs["event"].kwargs["transition_id"] == 3   # activate


def test_launch_defaults_are_the_sessions_and_bad_values_are_refused(monkeypatch, tmp_path):
    config = tmp_path / "config"
    session = bringup.planned_nodes(bringup.parse_args([]), config, tmp_path / "runs" / "s2",
                                    safety_key_file=tmp_path / "runs" / "s2" / "safety.key")
    actions, kinds = _run_launch_file(monkeypatch, {"config_dir": str(config), "runs_dir": str(tmp_path / "runs"),
                                                     "session_id": "s2", "activate_driver": "false"})
    nodes = [a for a in actions if isinstance(a, (kinds["Node"], kinds["LifecycleNode"]))]
    assert [n.kwargs["ros_arguments"] for n in nodes] == [s.ros_arguments() for s in session]
    assert not [a for a in actions if isinstance(a, kinds["EmitEvent"])]
    with pytest.raises(bed.BedOptionsError, match="backend"):
        _run_launch_file(monkeypatch, {"backend": "can0"})
    with pytest.raises(bed.BedOptionsError, match="NODE:NAME:=VALUE"):
        _run_launch_file(monkeypatch, {"set": "nobody:x:=1"})
    with pytest.raises(bed.BedOptionsError, match="cycles"):
        _run_launch_file(monkeypatch, {"cycles": "two"})
