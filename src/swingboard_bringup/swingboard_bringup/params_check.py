"""Params files and ``--set`` overrides checked against the nodes' declared parameters, before
anything starts.

rclpy silently ignores a params-file entry for a node or parameter it does not have (a typo keeps
the default) and the nodes print a traceback on malformed YAML after all of them have started.
``swingboard-session`` instead refuses, in one line per problem, a file that is not YAML, a node
name that is not one of the bed's nodes, or a parameter a node does not declare, naming the
nearest valid name (difflib). The declared names come from the nodes' own spec tables, so this
check cannot drift from what the nodes declare.
"""
from __future__ import annotations

import difflib
import pathlib

import yaml

# Declared by rclpy itself on every node.
RCLPY_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})
RCLPY_PREFIXES = ("qos_overrides.",)


class ParamsFileError(ValueError):
    """A params file or override that names what no node declares; the message is one line."""


def declared_parameters() -> dict[str, frozenset[str]]:
    """``{node name: names it declares}`` for every node swingboard-session can start."""
    from swingboard_common import names
    from swingboard_controller.controller_node import SPECS as CONTROLLER
    from swingboard_controller.safety_monitor import LIMIT_DEFINITIONS
    from swingboard_controller.safety_node import BASE_SPECS, hard_limit_specs, limit_specs
    from swingboard_controller.therapy_profiles import TherapySettings
    from swingboard_controller.trajectory_node import NODE_SPECS, setting_specs
    from swingboard_driver.driver_node import SPEC_BY_NAME as DRIVER
    from swingboard_recorder.recorder_node import SPECS as RECORDER

    hard = {d.name: d.hard for d in LIMIT_DEFINITIONS}
    safety = [s.name for s in (*BASE_SPECS, *hard_limit_specs(), *limit_specs(hard))]
    trajectory = [s.name for s in (*NODE_SPECS, *setting_specs(TherapySettings()))]
    declared = {names.DRIVER: frozenset(DRIVER), names.CONTROLLER: frozenset(CONTROLLER),
                names.SAFETY_MONITOR: frozenset(safety), names.TRAJECTORY_GENERATOR: frozenset(trajectory),
                names.RECORDER: frozenset(RECORDER)}
    try:  # the live-view nodes (swingboard_view), when installed
        from swingboard_view.foxglove_node import SPECS as FOXGLOVE
        from swingboard_view.linkage_state_node import SPECS as LINKAGE_STATE
    except ImportError:
        return declared
    declared[names.FOXGLOVE_BRIDGE] = frozenset(spec.name for spec in FOXGLOVE)
    declared[names.LINKAGE_STATE_PUBLISHER] = frozenset(spec.name for spec in LINKAGE_STATE)
    return declared


def _nearest(name: str, candidates) -> str:
    from swingboard_common.parameters import RENAMED_PARAMETERS

    if name in RENAMED_PARAMETERS and RENAMED_PARAMETERS[name] in candidates:
        return f" (renamed: it is now {RENAMED_PARAMETERS[name]!r})"
    match = difflib.get_close_matches(name, sorted(candidates), n=1, cutoff=0.6)
    return f" (did you mean {match[0]!r}?)" if match else ""


def _known(name: str, declared: frozenset[str]) -> bool:
    return name in declared or name in RCLPY_PARAMETERS or name.startswith(RCLPY_PREFIXES)


def _flatten(values: dict, prefix: str = "") -> list[str]:
    """Parameter names of a ``ros__parameters`` mapping (nested mappings are dotted names)."""
    result = []
    for key, value in values.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            result += _flatten(value, name + ".")
        else:
            result.append(name)
    return result


def _node_key(key: str) -> str:
    """``/driver``, ``driver`` -> ``driver``; wildcards (``/**``, ``*``) stay as they are."""
    return key.lstrip("/") if "*" not in key else key


def check_params_file(path: str | pathlib.Path, declared: dict[str, frozenset[str]] | None = None) -> None:
    """Raise ParamsFileError (one line) unless every entry of ``path`` names a declared parameter.

    A wildcard node key (``/**``) applies to every node: each of its names must be declared by
    at least one node.
    """
    declared = declared if declared is not None else declared_parameters()
    path = pathlib.Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise ParamsFileError(f"params file {path}: cannot read: {error.strerror}") from None
    except UnicodeDecodeError:
        raise ParamsFileError(f"params file {path}: not UTF-8 text") from None
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(error, "problem", None) or str(error).splitlines()[0]
        raise ParamsFileError(f"params file {path}: not valid YAML{where}: {problem}") from None
    if document is None:
        return
    if not isinstance(document, dict):
        raise ParamsFileError(f"params file {path}: expected a mapping of node names, got {type(document).__name__}")
    every = frozenset().union(*declared.values())
    for key, body in document.items():
        node = _node_key(str(key))
        if "*" not in node and node not in declared:
            raise ParamsFileError(f"params file {path}: unknown node {key!r}{_nearest(node, declared)}; "
                                  f"the nodes are {', '.join(sorted(declared))}")
        if not isinstance(body, dict) or "ros__parameters" not in body:
            raise ParamsFileError(f"params file {path}: node {key!r} has no 'ros__parameters:' mapping")
        values = body["ros__parameters"]
        if values is None:
            continue
        if not isinstance(values, dict):
            raise ParamsFileError(f"params file {path}: {key}: ros__parameters must be a mapping")
        known = every if "*" in node else declared[node]
        for name in _flatten(values):
            if not _known(name, known):
                raise ParamsFileError(f"params file {path}: {key}: unknown parameter {name!r}"
                                      f"{_nearest(name, known | RCLPY_PARAMETERS)}")


def check_override(node: str, assignment: str, declared: dict[str, frozenset[str]] | None = None) -> None:
    """``--set NODE:NAME:=VALUE``: NAME must be one ``NODE`` declares."""
    declared = declared if declared is not None else declared_parameters()
    name = assignment.partition(":=")[0]
    if node not in declared:
        raise ParamsFileError(f"--set {node}:{assignment}: unknown node {node!r}{_nearest(node, declared)}")
    if not _known(name, declared[node]):
        raise ParamsFileError(f"--set {node}:{assignment}: unknown parameter {name!r} of {node}"
                              f"{_nearest(name, declared[node] | RCLPY_PARAMETERS)}")


def check_session_inputs(params_files: list[str], set_entries: list[str]) -> None:
    """Every ``--params-file`` and every ``--set NODE:NAME:=VALUE`` of a session; ParamsFileError."""
    declared = declared_parameters()
    for path in params_files:
        check_params_file(path, declared)
    for entry in set_entries:
        node, sep, assignment = entry.partition(":")
        if sep and ":=" in assignment:
            check_override(node, assignment, declared)
