"""``swingboard``: the bed's command line where ros2cli is absent.

    swingboard param list|get|set|describe|dump NODE [NAME [VALUE]]
    swingboard session start|pause|resume|stop [--reason TEXT]
    swingboard estop [--reason TEXT]          therapist's emergency stop (Category 1)
    swingboard reset [--reason TEXT]          reset a latched STOP (refused while a cause is present)
    swingboard driver configure|activate|deactivate|cleanup|init|enable|halt|recover
    swingboard status [--once] [--duration S] live session / safety / board line
    swingboard panel [--host H] [--port P] [--token T]   the therapist panel (web page, docs/panel-and-live-view.md)

Every command uses the standard services the ros2 CLI uses, so on a real ROS install
``ros2 param set /trajectory_generator flexion_deg 20.0`` does the same as
``swingboard param set trajectory_generator flexion_deg 20.0``.
Exit status: 0 done, 1 refused or unreachable (one line on stderr), 2 bad usage.
"""
from __future__ import annotations

import argparse
import math
import sys

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from std_srvs.srv import Trigger
from swingboard_common import names
from swingboard_common.qos import LATCHED, STATUS
from swingboard_msgs.msg import BoardState, SafetyStatus, SessionStatus
from swingboard_msgs.srv import Command

from . import parameter_tool
from .ros_client import RosClient, ServiceError

_SESSION_SERVICES = {"start": names.SESSION_START, "pause": names.SESSION_PAUSE,
                     "resume": names.SESSION_RESUME, "stop": names.SESSION_STOP}
_LIFECYCLE = {"configure": Transition.TRANSITION_CONFIGURE,
              "activate": Transition.TRANSITION_ACTIVATE,
              "deactivate": Transition.TRANSITION_DEACTIVATE,
              "cleanup": Transition.TRANSITION_CLEANUP}
_DRIVER_TRIGGERS = {"init": names.DRIVER_INIT, "enable": names.DRIVER_ENABLE,
                    "halt": names.DRIVER_HALT, "recover": names.DRIVER_RECOVER}


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="swingboard", description=__doc__.split("\n\n")[0])
    parser.add_argument("--timeout", type=float, default=5.0, help="service timeout, s")
    commands = parser.add_subparsers(dest="command", required=True)

    param = commands.add_parser("param", help="list/get/set/describe/dump node parameters")
    param.add_argument("verb", choices=["list", "get", "set", "describe", "dump"])
    param.add_argument("node")
    param.add_argument("name", nargs="?")
    param.add_argument("value", nargs="?")

    session = commands.add_parser("session", help="start/pause/resume/stop the therapy session")
    session.add_argument("verb", choices=sorted(_SESSION_SERVICES))
    session.add_argument("--reason", default="command line")

    for command, text in (("estop", "therapist's emergency stop (Category 1)"),
                          ("reset", "reset a latched safety STOP")):
        sub = commands.add_parser(command, help=text)
        sub.add_argument("--reason", default="command line")

    driver = commands.add_parser("driver", help="driver lifecycle and CiA 402 services")
    driver.add_argument("verb", choices=[*_LIFECYCLE, *_DRIVER_TRIGGERS])

    status = commands.add_parser("status", help="live status line")
    status.add_argument("--once", action="store_true", help="print one line and exit")
    status.add_argument("--duration", type=float, default=math.inf, help="stop after S seconds")

    panel = commands.add_parser("panel", help="the therapist panel: a local web page (see swingboard panel --help)",
                                add_help=False)
    panel.add_argument("panel_args", nargs=argparse.REMAINDER)
    return parser


def _param(client: RosClient, args) -> str:
    if args.verb == "list":
        return "\n".join("  " + name for name in parameter_tool.list_names(client, args.node))
    if args.verb == "dump":
        return parameter_tool.dump(client, args.node).rstrip()
    if not args.name:
        raise ValueError(f"param {args.verb} needs a parameter name")
    if args.verb == "get":
        value = parameter_tool.get_values(client, args.node, [args.name])[args.name]
        return f"{args.name}: {value!r}"
    if args.verb == "describe":
        return parameter_tool.describe(client, args.node, [args.name])
    if args.value is None:
        raise ValueError("param set needs a value")
    return parameter_tool.set_value(client, args.node, args.name, args.value)


def _command(client: RosClient, service: str, reason: str, timeout: float) -> str:
    response = client.call(Command, service, Command.Request(reason=reason), timeout)
    if not response.success:
        raise parameter_tool.ParameterRefused(response.message)
    return response.message or "done"


def _driver(client: RosClient, verb: str, timeout: float) -> str:
    if verb in _LIFECYCLE:
        request = ChangeState.Request()
        request.transition.id = _LIFECYCLE[verb]
        response = client.call(ChangeState, f"/{names.DRIVER}/change_state", request, timeout)
        if not response.success:
            raise parameter_tool.ParameterRefused(f"driver refused {verb} (see its log)")
        return f"driver: {verb} done"
    service = f"/{names.DRIVER}/{_DRIVER_TRIGGERS[verb].removeprefix('~/')}"
    response = client.call(Trigger, service, Trigger.Request(), timeout)
    if not response.success:
        raise parameter_tool.ParameterRefused(response.message)
    return response.message or f"driver: {verb} done"


def _status(client: RosClient, once: bool, duration: float) -> str:
    latest = {}
    node = client.node
    node.create_subscription(SessionStatus, names.SESSION_STATUS,
                             lambda m: latest.__setitem__("session", m), LATCHED)
    node.create_subscription(SafetyStatus, names.SAFETY_STATUS,
                             lambda m: latest.__setitem__("safety", m), STATUS)
    node.create_subscription(BoardState, names.BOARD_STATE,
                             lambda m: latest.__setitem__("board", m), STATUS)
    elapsed = 0.0
    while elapsed < duration:
        client.spin_for(1.0)
        elapsed += 1.0
        line = format_status(latest)
        if once:
            return line
        print(line, flush=True)
    return ""


_LEVELS = {SafetyStatus.LEVEL_OK: "OK", SafetyStatus.LEVEL_WARN: "WARN", SafetyStatus.LEVEL_STOP: "STOP"}


def format_status(latest: dict) -> str:
    """One status line from the latest SessionStatus / SafetyStatus / BoardState (any may be absent)."""
    parts = []
    session = latest.get("session")
    if session is None:
        parts.append("session: no status")
    else:
        cycles = f"{session.cycle}/{session.cycles_total}" if session.cycles_total else str(session.cycle)
        parts.append(f"session: {session.state_name} {session.profile} cycle {cycles} "
                     f"range +{math.degrees(session.range_flexion):.1f}/"
                     f"{math.degrees(session.range_extension):.1f} deg")
    safety = latest.get("safety")
    if safety is None:
        parts.append("safety: no status")
    else:
        faults = ", ".join(fault.name for fault in safety.active_faults)
        parts.append(f"safety: {_LEVELS.get(safety.level, safety.level)}" + (f" ({faults})" if faults else ""))
    board = latest.get("board")
    if board is not None:
        parts.append(f"board {math.degrees(board.board_angle):+.1f} deg, torque {board.measured_torque:+.2f} N*m"
                     + (" [sim]" if board.simulated else ""))
    return " | ".join(parts)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == "panel":        # its own options (aiohttp server, no ROS client here)
        from . import panel

        return panel.main(argv[1:])
    args = _parser().parse_args(argv)
    try:
        with RosClient() as client:
            if args.command == "param":
                output = _param(client, args)
            elif args.command == "session":
                output = _command(client, _SESSION_SERVICES[args.verb], args.reason, args.timeout)
            elif args.command == "estop":
                output = _command(client, names.EMERGENCY_STOP, args.reason, args.timeout)
            elif args.command == "reset":
                output = _command(client, names.SAFETY_RESET, args.reason, args.timeout)
            elif args.command == "driver":
                output = _driver(client, args.verb, args.timeout)
            else:
                output = _status(client, args.once, args.duration)
    except (ServiceError, parameter_tool.ParameterRefused, KeyError, ValueError) as error:
        message = error.args[0] if error.args else str(error)
        print(f"swingboard: {message}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 0
    if output:
        print(output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
