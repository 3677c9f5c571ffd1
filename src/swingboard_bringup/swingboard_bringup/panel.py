"""``swingboard panel``: the therapist panel, a local web page of the running bed.

An aiohttp server (``--host``, 127.0.0.1 by default; any other address needs ``--token``) serves
one page (``panel_static/``, nothing fetched from elsewhere) and a WebSocket that pushes the bed's
picture (:class:`~swingboard_bringup.panel_model.PanelModel`) ten times a second. The controls go
through the same code as the ``swingboard`` CLI (:class:`~swingboard_bringup.ros_client.RosClient`,
:mod:`~swingboard_bringup.parameter_tool`): session start/pause/resume/stop, e-stop and reset
over their ``swingboard_msgs/srv/Command`` services, speed/range/cycles and presets over the
standard parameter services. Each control answers with what the node said (its refusal reason
included) only after the node answered: the page changes nothing on its own.

One thread owns the ROS client: it spins, takes the newest board state and setpoint every
``SAMPLE_PERIOD`` (from subscriptions no executor runs, so the 1 kHz topics cost no executor
rounds), and runs the controls the web handlers hand it, one at a time.

SafetyStatus is verified with the bed's key (``--safety-key-file``; ``swingboard-session --panel``
passes the run directory's): only an authentic, newer status is shown as the bed's and counts as
its heartbeat; one that fails is ignored and counted on the page. Without a key the status is shown
marked "not verified" (:mod:`~swingboard_bringup.panel_model`).
"""
from __future__ import annotations

import argparse
import asyncio
import concurrent.futures
import hmac
import json
import os
import pathlib
import queue
import secrets
import sys
import threading
import time

from .panel_model import ACTIONS, THERAPY_SETTINGS, Cause, PanelModel, command_result

STATIC = pathlib.Path(__file__).resolve().parent / "panel_static"
LOOPBACK = ("127.0.0.1", "localhost", "::1")
SAMPLE_PERIOD = 0.05     # s between takes of the newest board state / setpoint
PUSH_PERIOD = 0.1        # s between two pictures pushed to each page
SERVICE_TIMEOUT = 5.0    # s a control waits for the node's answer


class RosWorker(threading.Thread):
    """The panel's ROS side in its own thread (see the module docstring)."""

    def __init__(self, model: PanelModel, clock=time.monotonic, safety_key: bytes | None = None):
        from swingboard_common.safety_auth import StatusAuthenticator

        super().__init__(name="panel-ros", daemon=True)
        self.model = model
        self.clock = clock
        self.authenticator = StatusAuthenticator(safety_key)
        self.lock = threading.Lock()
        self._jobs: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        self.ready = threading.Event()
        self.error: BaseException | None = None

    def submit(self, job) -> concurrent.futures.Future:
        """Run ``job(client)`` in the ROS thread; the future has its result or exception."""
        future: concurrent.futures.Future = concurrent.futures.Future()
        self._jobs.put((job, future))
        return future

    def stop(self) -> None:
        self._stop.set()

    def run(self) -> None:
        try:
            self._run()
        except BaseException as error:  # reported by the server, never silent
            self.error = error
            self.ready.set()

    def _run(self) -> None:
        from swingboard_common import names
        from swingboard_common.intake import TakenByThread, taken_by_thread
        from swingboard_common.qos import CONTROL_LATEST, LATCHED, STATUS
        from swingboard_msgs.msg import BoardState, SafetyStatus, SessionStatus, TherapySetpoint

        from .ros_client import RosClient

        with RosClient("swingboard_panel", own_signals=True) as client:
            node = client.node
            node.create_subscription(SessionStatus, names.SESSION_STATUS, self._on_session, LATCHED)
            node.create_subscription(SafetyStatus, names.SAFETY_STATUS, self._on_safety, STATUS)
            group = TakenByThread()
            board = node.create_subscription(BoardState, names.BOARD_STATE, taken_by_thread, CONTROL_LATEST,
                                             callback_group=group)
            setpoint = node.create_subscription(TherapySetpoint, names.SETPOINT, taken_by_thread,
                                                CONTROL_LATEST, callback_group=group)
            self.model.start(self.clock())
            self.ready.set()
            next_sample = 0.0
            while not self._stop.is_set():
                try:
                    job, future = self._jobs.get_nowait()
                except queue.Empty:
                    client.executor.spin_once(timeout_sec=0.01)
                else:
                    if future.set_running_or_notify_cancel():
                        try:
                            future.set_result(job(client))
                        except BaseException as error:
                            future.set_exception(error)
                if self.clock() >= next_sample:
                    next_sample = self.clock() + SAMPLE_PERIOD
                    self._take(board, setpoint)

    @staticmethod
    def _newest(subscription):
        newest = None
        with subscription.handle:
            while (taken := subscription.handle.take_message(subscription.msg_type, False)) is not None:
                newest = taken[0]
        return newest

    def _take(self, board_subscription, setpoint_subscription) -> None:
        board = self._newest(board_subscription)
        setpoint = self._newest(setpoint_subscription)
        with self.lock:
            if setpoint is not None:
                self.model.update_setpoint(setpoint.board_angle)
            if board is not None:
                stamp = board.header.stamp.sec + board.header.stamp.nanosec * 1e-9
                self.model.update_board(stamp, board.board_angle,
                                        (board.board_point_velocity.x, board.board_point_velocity.y),
                                        board.simulated)

    def _on_session(self, message) -> None:
        with self.lock:
            self.model.update_session(self.clock(), state_name=message.state_name, profile=message.profile,
                                      cycle=message.cycle, cycles_total=message.cycles_total,
                                      elapsed=message.elapsed, remaining=message.remaining,
                                      range_flexion=message.range_flexion,
                                      range_extension=message.range_extension, last_event=message.last_event)

    def _on_safety(self, message) -> None:
        causes = [Cause(fault.name, fault.text, {0: "OK", 1: "WARN", 2: "STOP"}.get(fault.level, "?"))
                  for fault in message.active_faults]
        with self.lock:
            if not self.authenticator.enabled:
                self.model.update_safety(self.clock(), level=message.level, stop_category=message.stop_category,
                                         latched=message.latched, causes=causes, auth="no key")
            elif self.authenticator.accept_safety(message):
                self.model.update_safety(self.clock(), level=message.level, stop_category=message.stop_category,
                                         latched=message.latched, causes=causes, auth="verified")
            else:
                self.model.reject_safety(self.clock(), level=message.level)

    def snapshot(self) -> dict:
        with self.lock:
            return self.model.snapshot(self.clock())


# --- the controls, each run in the ROS thread -------------------------------------------------
def _service_for(action: str) -> str:
    from swingboard_common import names

    return {"start": names.SESSION_START, "pause": names.SESSION_PAUSE, "resume": names.SESSION_RESUME,
            "stop": names.SESSION_STOP, "estop": names.EMERGENCY_STOP, "reset": names.SAFETY_RESET}[action]


def command_job(action: str, reason: str):
    """A session / safety command through its Command service; the node's answer as it is."""
    def job(client):
        from swingboard_msgs.srv import Command

        response = client.call(Command, _service_for(action), Command.Request(reason=reason), SERVICE_TIMEOUT)
        return command_result(response.success, response.message, action)
    return job


def typed_text(text: str, current) -> str:
    """``text`` as a value of ``current``'s type (a number field gives "80" for a double parameter).

    Raises
    ------
    ValueError
        ``text`` is not a number where the parameter is one.
    """
    if isinstance(current, bool) or not isinstance(current, (int, float)):
        return text
    try:
        return repr(float(text)) if isinstance(current, float) else str(int(float(text)))
    except ValueError:
        raise ValueError(f"{text!r} is not a number") from None


def parameter_job(node: str, name: str, text: str):
    """One parameter set through ``set_parameters``; a refusal carries the node's reason."""
    def job(client):
        from . import parameter_tool

        try:
            current = parameter_tool.get_values(client, node, [name])[name]
            value = typed_text(text, current)
            return command_result(True, parameter_tool.set_value(client, node, name, value), "set")
        except ValueError as error:
            return command_result(False, f"{name} = {text} refused: {error}", "set")
        except parameter_tool.ParameterRefused as refused:
            return command_result(False, f"{name} = {text} refused: {refused}", "set")
    return job


def settings_job(node: str, names_: tuple[str, ...]):
    """Current values and ranges of the offered settings (get/describe_parameters)."""
    def job(client):
        from rcl_interfaces.srv import DescribeParameters

        from . import parameter_tool
        from .ros_client import node_path

        values = parameter_tool.get_values(client, node, list(names_))
        response = client.call(DescribeParameters, node_path(node) + "/describe_parameters",
                               DescribeParameters.Request(names=list(names_)), SERVICE_TIMEOUT)
        result = {}
        for descriptor in response.descriptors:
            ranges = list(descriptor.floating_point_range) + list(descriptor.integer_range)
            result[descriptor.name] = {
                "value": values[descriptor.name], "description": descriptor.description,
                "min": ranges[0].from_value if ranges else None, "max": ranges[0].to_value if ranges else None}
        presets_dir = parameter_tool.get_values(client, node, ["presets_directory"])["presets_directory"]
        directory = pathlib.Path(presets_dir) if presets_dir else \
            pathlib.Path(os.environ.get("SWINGBOARD_ROOT", os.getcwd())) / "config" / "presets"
        presets = sorted(path.stem for path in directory.glob("*.yaml")) if directory.is_dir() else []
        return {"settings": result, "presets": presets}
    return job


# --- the web side -----------------------------------------------------------------------------
def make_app(worker: RosWorker, token: str | None = None, report_dir: pathlib.Path | None = None):
    """The aiohttp application of the panel (tests build it too)."""
    from aiohttp import web

    from swingboard_common import names

    @web.middleware
    async def require_token(request, handler):
        if token is not None:
            given = request.query.get("token") or request.headers.get("X-Panel-Token", "")
            if not hmac.compare_digest(given.encode(), token.encode()):
                raise web.HTTPUnauthorized(text="this panel needs its token: open the URL printed at its start")
        return await handler(request)

    async def run(job, timeout=SERVICE_TIMEOUT + 2.0):
        return await asyncio.wait_for(asyncio.wrap_future(worker.submit(job)), timeout)

    async def answer(job, action):
        from .ros_client import ServiceError

        try:
            return web.json_response(await run(job))
        except (ServiceError, KeyError, ValueError) as error:
            return web.json_response(command_result(False, error.args[0] if error.args else str(error), action))
        except asyncio.TimeoutError:
            return web.json_response(command_result(False, f"{action}: no answer from the bed", action))

    async def index(request):
        return web.FileResponse(STATIC / "panel.html")

    async def command(request):
        body = await request.json()
        action = body.get("action")
        if action not in ACTIONS:
            return web.json_response(command_result(False, f"unknown action {action!r}", str(action)), status=400)
        return await answer(command_job(action, f"therapist panel: {action}"), action)

    async def parameter(request):
        body = await request.json()
        name, value = body.get("name"), str(body.get("value", "")).strip()
        if name not in THERAPY_SETTINGS + ("preset",) or not value:
            return web.json_response(command_result(False, f"not a panel setting: {name!r}", "set"), status=400)
        return await answer(parameter_job(names.TRAJECTORY_GENERATOR, name, value), "set")

    async def settings(request):
        from .ros_client import ServiceError

        try:
            return web.json_response(await run(settings_job(names.TRAJECTORY_GENERATOR, THERAPY_SETTINGS)))
        except (ServiceError, KeyError, asyncio.TimeoutError) as error:
            return web.json_response({"error": str(error) or "no answer from the bed"}, status=503)

    async def live(request):
        ws = web.WebSocketResponse(heartbeat=2.0)
        await ws.prepare(request)
        try:
            while not ws.closed:
                picture = worker.snapshot()
                if report_dir is not None and (report_dir / "index.html").is_file():
                    picture["report"] = "report/index.html"
                await ws.send_str(json.dumps(picture))
                await asyncio.sleep(PUSH_PERIOD)
        except (ConnectionResetError, RuntimeError):
            pass
        return ws

    app = web.Application(middlewares=[require_token])
    app.router.add_get("/", index)
    app.router.add_static("/static/", STATIC)
    app.router.add_post("/api/command", command)
    app.router.add_post("/api/parameter", parameter)
    app.router.add_get("/api/settings", settings)
    app.router.add_get("/ws", live)
    if report_dir is not None:
        report_dir.mkdir(parents=True, exist_ok=True)
        app.router.add_static("/report/", report_dir)
    return app


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="swingboard panel", description="the therapist panel (a local web page)")
    parser.add_argument("--host", default="127.0.0.1",
                        help="address to bind (default 127.0.0.1; any other needs --token)")
    parser.add_argument("--port", type=int, default=8080, help="TCP port (default 8080)")
    parser.add_argument("--token", help="access token required on every request (mandatory off loopback); "
                                        "'generate' makes one")
    parser.add_argument("--report-dir", type=pathlib.Path, help="where the session report will appear (linked)")
    parser.add_argument("--safety-key-file", type=pathlib.Path,
                        help="the bed's safety key (<run directory>/safety.key): SafetyStatus is shown only "
                             "when its MAC verifies; without it every status is marked 'not verified'")
    return parser


def check_binding(host: str, token: str | None) -> str | None:
    """The token to use; raises ValueError when a non-loopback address comes without one."""
    if token == "generate":
        token = secrets.token_urlsafe(18)
    if host not in LOOPBACK and not token:
        raise ValueError(f"--host {host} makes the panel reachable from the network: give --token "
                         "(or --token generate)")
    return token


def main(argv=None) -> int:
    """``swingboard panel [--host H] [--port P] [--token T] [--report-dir DIR] [--safety-key-file KEY]``."""
    from aiohttp import web

    args = _parser().parse_args(argv)
    try:
        token = check_binding(args.host, args.token)
    except ValueError as error:
        print(f"swingboard panel: {error}", file=sys.stderr)
        return 2
    key = None
    if args.safety_key_file is not None:
        from swingboard_common.safety_auth import SafetyKeyError, load_key
        try:
            key = load_key(args.safety_key_file)
        except SafetyKeyError as error:
            print(f"swingboard panel: {error}", file=sys.stderr)
            return 2
    worker = RosWorker(PanelModel(), safety_key=key)
    worker.start()
    worker.ready.wait(30.0)
    if worker.error is not None:
        print(f"swingboard panel: ROS client failed: {worker.error}", file=sys.stderr)
        return 1
    query = f"?token={token}" if token else ""
    print(f"swingboard panel: http://{args.host}:{args.port}/{query} "
          f"(ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')})", flush=True)
    try:
        web.run_app(make_app(worker, token, args.report_dir), host=args.host, port=args.port,
                    print=None, handle_signals=True)
    finally:
        worker.stop()
        worker.join(5.0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
