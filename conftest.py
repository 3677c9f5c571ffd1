"""pytest harness shared by every test of the repo (unit, node and system tests).

Isolation rules, enforced here so no test has to remember them:

* DDS stays on loopback: the project's Fast DDS profile and
  ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` are set before rclpy is imported anywhere.
* Each test that touches ROS gets its own ``ROS_DOMAIN_ID``, reserved with a lock file so
  concurrent test runs on the same machine never share one.
* Every node and every process a test creates is destroyed / ended by PID at teardown.
"""
from __future__ import annotations

import contextlib
import itertools
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

REPO_ROOT = pathlib.Path(__file__).resolve().parent
DDS_PROFILE = REPO_ROOT / "config" / "dds" / "fastdds_loopback.xml"

# Before any rclpy import (test modules are imported after this conftest).
os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = str(DDS_PROFILE)
os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(DDS_PROFILE)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
os.environ["ROS_PYTHON_CHECK_FIELDS"] = "1"
os.environ.setdefault("SWINGBOARD_ROOT", str(REPO_ROOT))

# Domain ids tests may take; the run.sh default (42) is outside this range.
_DOMAIN_RANGE = range(100, 230)
# Each reservation starts looking one domain further than the last: a test never gets the domain
# the test before it has just released, whose bed's participants can still answer discovery for a
# moment after their processes were ended (a session then refuses the domain as another bed's).
_DOMAIN_TURNS = itertools.count()


def _reserve_test_domain():
    """``reserve_domain_id`` over the tests' range, starting past the previous reservation."""
    from swingboard_common.domains import reserve_domain_id

    return reserve_domain_id(_DOMAIN_RANGE, start=os.getpid() + next(_DOMAIN_TURNS))


def pytest_configure(config):
    config.addinivalue_line("markers", "damaged_bags: the test damages bags on purpose; the bag check "
                            "after each test (check_bags_after_test) leaves them alone")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    setattr(item, f"_report_{report.when}", report)


def bag_problems(directory: pathlib.Path) -> list[str]:
    """What is wrong with one recorded bag directory; [] for a good one.

    A good bag: the project's reader (:class:`swingboard_recorder.bag_reader.Bag`) reads every
    file to its footer with no problem (messages in log-time order in each file, as
    ``mcap doctor --strict-message-order`` wants), and both it and the independent ``rosbags``
    reader count, per topic, what ``metadata.yaml`` says.
    """
    import collections

    import yaml
    from rosbags.rosbag2 import Reader
    from swingboard_recorder.bag_reader import Bag

    problems = []
    info = yaml.safe_load((directory / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    expected = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    bag = Bag(directory)
    counted = collections.Counter(message.topic for message in bag.messages())
    problems += bag.problems
    if {t: n for t, n in expected.items() if n} != dict(counted):
        problems.append(f"swingboard reader counts {dict(counted)}, metadata.yaml {expected}")
    if sum(expected.values()) != info["message_count"]:
        problems.append(f"metadata.yaml: message_count {info['message_count']} is not the sum of the topics'")
    try:
        with Reader(directory) as reader:
            listed = {c.topic: c.msgcount for c in reader.connections}
            read = collections.Counter(c.topic for c, _, _ in reader.messages())
            times = [t for _, t, _ in reader.messages()]
    except Exception as error:  # what the independent reader refuses is the finding
        return problems + [f"rosbags cannot read it: {type(error).__name__}: {error}"]
    if listed != expected:
        problems.append(f"rosbags lists {listed}, metadata.yaml {expected}")
    if {t: n for t, n in expected.items() if n} != dict(read):
        problems.append(f"rosbags reads {dict(read)}, metadata.yaml {expected}")
    if times != sorted(times):
        problems.append("rosbags reads the messages out of time order")
    return problems


@pytest.fixture(autouse=True)
def check_bags_after_test(request):
    """After a passed test that used ``tmp_path``: every bag directory in it is a good bag.

    So every bag the test suite records or writes passes the ordering and reader checks of
    :func:`bag_problems`; a test that damages bags on purpose is marked ``damaged_bags``.
    """
    if "tmp_path" not in request.fixturenames or request.node.get_closest_marker("damaged_bags"):
        yield
        return
    root = request.getfixturevalue("tmp_path")   # set up before (so torn down after) this fixture
    yield
    report = getattr(request.node, "_report_call", None)
    if report is None or not report.passed:
        return
    found = {}
    for metadata in sorted(root.rglob("metadata.yaml")):
        problems = bag_problems(metadata.parent)
        if problems:
            found[str(metadata.parent.relative_to(root))] = problems
    assert not found, f"bags with problems: {found}"


@pytest.fixture
def ros_domain_id():
    """A ROS domain id reserved for this test only."""
    with _reserve_test_domain() as domain_id:
        yield domain_id


@pytest.fixture
def unheld_domain_id():
    """A ROS domain id no swingboard process holds, released at once: for a test that starts
    ``swingboard-session``, which holds its own domain (one bed per domain)."""
    with _reserve_test_domain() as domain_id:
        return domain_id


@pytest.fixture
def ros_env(ros_domain_id):
    """Environment for node processes a test starts: loopback DDS on the test's domain."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(ros_domain_id)
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.fixture
def ros_context(ros_domain_id):
    """An initialised rclpy Context on the test's own domain; shut down at teardown."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    yield context
    with contextlib.suppress(Exception):
        rclpy.shutdown(context=context)


class NodeFactory:
    """Creates nodes and executors in one context and destroys all of them at teardown."""

    def __init__(self, context):
        self.context = context
        self._nodes = []
        self._executors = []

    def node(self, name_or_class, *args, **kwargs):
        """``node("name")`` makes a plain rclpy Node; ``node(SomeNodeClass, ...)`` builds that class."""
        from rclpy.node import Node

        kwargs.setdefault("context", self.context)
        if isinstance(name_or_class, str):
            created = Node(name_or_class, *args, **kwargs)
        else:
            created = name_or_class(*args, **kwargs)
        self._nodes.append(created)
        return created

    def executor(self, *nodes):
        """A SingleThreadedExecutor in this context with the given nodes added."""
        from rclpy.executors import SingleThreadedExecutor

        executor = SingleThreadedExecutor(context=self.context)
        for node in nodes:
            executor.add_node(node)
        self._executors.append(executor)
        return executor

    def destroy_all(self):
        for executor in self._executors:
            with contextlib.suppress(Exception):
                executor.shutdown(timeout_sec=1.0)
        for node in reversed(self._nodes):
            with contextlib.suppress(Exception):
                node.destroy_node()
        self._nodes.clear()
        self._executors.clear()


@pytest.fixture
def ros_nodes(ros_context):
    """Factory for nodes/executors on the test's context; everything is destroyed at teardown."""
    factory = NodeFactory(ros_context)
    yield factory
    factory.destroy_all()


def spin_until(executor, predicate, timeout_sec, step_sec=0.01):
    """Spin ``executor`` until ``predicate()`` is true or ``timeout_sec`` passes; returns the predicate."""
    deadline = time.monotonic() + timeout_sec
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=step_sec)
    return bool(predicate())


@pytest.fixture
def spin():
    """``spin(executor, predicate, timeout_sec)``: see :func:`spin_until`."""
    return spin_until


class ProcessGroup:
    """Starts processes for a test and ends exactly those, by PID, at teardown."""

    def __init__(self, env, log_dir):
        self.env = env
        self.log_dir = log_dir
        self._procs = []

    def start(self, argv, name=None, env=None, **kwargs):
        name = name or pathlib.Path(argv[0]).name
        log = open(self.log_dir / f"{name}-{len(self._procs)}.log", "wb")
        merged = dict(self.env)
        merged.update(env or {})
        proc = subprocess.Popen(argv, env=merged, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True, **kwargs)
        proc.log_path = log.name
        self._procs.append((proc, log))
        return proc

    def python(self, code_or_args, name="python", **kwargs):
        """Start ``sys.executable`` with ``-c code`` (a string) or with an argument list."""
        args = ["-c", code_or_args] if isinstance(code_or_args, str) else list(code_or_args)
        return self.start([sys.executable, *args], name=name, **kwargs)

    @staticmethod
    def stop(proc, timeout_sec=5.0):
        """SIGINT, then SIGTERM, then SIGKILL: only this PID."""
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if proc.poll() is not None:
                return proc.returncode
            with contextlib.suppress(ProcessLookupError):
                os.kill(proc.pid, sig)
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=timeout_sec)
        return proc.wait()

    def stop_all(self):
        for proc, log in reversed(self._procs):
            self.stop(proc)
            log.close()
        self._procs.clear()


@pytest.fixture
def processes(ros_env, tmp_path):
    """Start node processes on the test's domain; all are ended by PID at teardown."""
    group = ProcessGroup(ros_env, tmp_path)
    yield group
    group.stop_all()
