"""What ``ros2 node list/info`` shows of the bed: one node per process, renamable with ``-r __node:=X``."""
from __future__ import annotations

import pathlib
import time

import pytest
import yaml

from swingboard_bringup import bringup
from swingboard_common import names

pytestmark = [pytest.mark.node, pytest.mark.slow]

REPO = pathlib.Path(__file__).resolve().parents[1]


def test_every_node_is_one_renamable_node_with_its_parameters_and_topics(processes, ros_nodes, spin, tmp_path):
    renamed = {node: f"bed2_{node}" for node in bringup.START_ORDER}
    for node, new_name in renamed.items():
        # A params file is keyed by node name: the renamed node gets its file under the new name.
        params = yaml.safe_load((REPO / "config" / f"{node}.yaml").read_text())
        params_file = tmp_path / f"{new_name}.yaml"
        params_file.write_text(yaml.safe_dump({new_name: params[node]}))
        extra = [f"output_directory:={tmp_path}", "session_id:=graph"] if node == names.RECORDER else []
        argv = bringup.node_argv(node, REPO / "config", [], extra)
        argv[argv.index("--params-file") + 1] = str(params_file)
        processes.start(argv + ["-r", f"__node:={new_name}"], name=node)
    watcher = ros_nodes.node("graph_watcher")
    executor = ros_nodes.executor(watcher)

    def graph():
        return sorted(n for n, _ in watcher.get_node_names_and_namespaces() if n != "graph_watcher")

    def services():
        return {name for name, _ in watcher.get_service_names_and_types()}

    wanted_services = {f"/{new_name}/list_parameters" for new_name in renamed.values()}
    assert spin(executor, lambda: set(renamed.values()) <= set(graph()) and wanted_services <= services(),
                60.0), graph()
    spin(executor, lambda: False, 1.0)   # anything else those processes put on the graph shows up too
    assert graph() == sorted(renamed.values()), "one node per process, each under its new name"
    # what a node subscribes to is listed under that node (ros2 node info)
    subscribed = {node: {topic for topic, _ in watcher.get_subscriber_names_and_types_by_node(new_name, "/")}
                  for node, new_name in renamed.items()}
    assert {names.BOARD_STATE, names.SETPOINT, names.TORQUE_COMMAND, names.HAND_SWITCH} <= \
        subscribed[names.SAFETY_MONITOR]
    assert set(names.TOPIC_TYPES) - {names.PARAMETER_EVENTS, names.ROSOUT, names.DIAGNOSTICS} <= \
        subscribed[names.RECORDER]
    assert f"/{renamed[names.DRIVER]}/change_state" in services()
    assert f"/{renamed[names.DRIVER]}/init" in services()
    for new_name in renamed.values():
        assert f"/{new_name}/get_parameters" in services(), new_name
