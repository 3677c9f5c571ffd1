"""The ``driver`` lifecycle node: a thin rclpy shell around the CiA 402 master.

configure: open the backend, NMT reset + SDO configuration, start the cyclic thread (the drive
stays disabled, BoardState flows). activate: walk to Operation enabled with zero torque and a
bounded timeout. deactivate: quick stop, then disabled. cleanup/shutdown: stop and release.
"""
from __future__ import annotations

import math
import os
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from swingboard_common import names, qos
from swingboard_common.entry import run_node
from swingboard_common.intake import TakenByThread, taken_by_thread
from swingboard_common.safety_auth import SafetyKeyError, StatusAuthenticator, key_from_parameter
from swingboard_common.parameters import ParameterSpec, declare_parameters, validate_choices
from swingboard_common.simtime import stamp_ns, to_stamp, uses_sim_time
from swingboard_msgs.msg import BoardState, SafetyStatus, TherapySetpoint, TorqueCommand
from swingboard_msgs.srv import InjectFault

from . import fault_injection
from .backends import BACKENDS, BackendError, BackendOptions, dynamics_plant_factory, open_stack
from .board import board_kinematics, crank_limits_for_board_envelope
from .can_link import LinkError, LinkSettings
from .cia402 import MODES_BY_NAME, DriveState
from .drive_description import load_description, resolve_description
from .command_gate import CommandGate, GateSettings
from .cyclic import CyclicRunner, LockstepRunner
from .lockstep import StepInputs
from .master import INHIBIT_SAFETY_NOT_OK, POWERED, STALE_REACTIONS, DriveMaster, Supervision
from .realtime import make_current_thread_realtime
from .units import DriveScaling

# python-can interfaces of wired CAN adapters (socketcand: SocketCAN over TCP, bind 127.0.0.1 in
# tests). Interfaces that carry CAN frames over the LAN are not offered.
CAN_INTERFACES = ("socketcan", "socketcand", "pcan", "kvaser", "ixxat", "vector", "slcan")
SPECS = [
    ParameterSpec("backend", "sim_can", "socketcan (the bed), sim_can (emulated drive on a virtual CAN bus) "
                  "or plant (simulated plant, no CAN)", choices=BACKENDS),
    ParameterSpec("autostart", False, "configure and activate at start-up"),
    ParameterSpec("fault_injection", False, "serve ~/inject_fault (sim_can only): tests and drills inject "
                  "CAN faults into the emulated drive from outside the process", read_only=True),
    ParameterSpec("allow_sim_fallback", False, "if the CAN interface cannot be opened: true = run on the "
                  "simulated plant (reported loudly), false = configure fails"),
    ParameterSpec("can_interface", "socketcan", "python-can interface of the bed's bus (wired CAN "
                  "adapters only: an interface that carries CAN over the LAN is refused)",
                  choices=CAN_INTERFACES),
    ParameterSpec("can_channel", "can0", "CAN channel of the bed's bus"),
    ParameterSpec("can_bitrate", 1_000_000, "bit/s (the cyclic exchange needs 1 Mbit/s); must equal the drive "
                  "description's bitrate", 125_000, 1_000_000),
    ParameterSpec("can_host", "127.0.0.1", "socketcand only: host of the socketcand server (loopback only)"),
    ParameterSpec("can_port", 29536, "socketcand only: TCP port of the socketcand server", 1, 65535),
    ParameterSpec("drive_description", "swingboard_emulated.yaml", "drive description file (config/drives/*.yaml: "
                  "EDS, node id, SDO writes, PDO maps, units, polarity, crank zero); a bare name is taken from "
                  "the installed share/swingboard_driver/drives"),
    ParameterSpec("candump_log", "", "path of a candump-format log of every frame, inside run_directory "
                  "(a relative path is taken from there); empty = off"),
    ParameterSpec("safety_key_file", "", "path of the bed's safety key (swingboard-session creates it, "
                  "mode 0600): only SafetyStatus authenticated with it counts; empty = authentication "
                  "off (development only)", read_only=True),
    ParameterSpec("run_directory", "", "directory the driver may write into (candump_log); empty = the "
                  "working directory; swingboard-session passes its run directory", read_only=True),
    ParameterSpec("master_node_id", 1, "CANopen node id of this master (its heartbeat)", 1, 127),
    ParameterSpec("cycle_period", 0.001, "s, SYNC period of the cyclic loop", 0.0005, 0.01),
    ParameterSpec("control_period", 0.004, "s, host control period (the ROS loop's rate, 4 ms = 250 Hz): one "
                  "BoardState every N = control_period / cycle_period SYNC cycles, the drive's SYNC stays at "
                  "cycle_period; in simulation (use_sim_time) one lockstep step of N drive cycles with its /clock",
                  0.0005, 0.05),
    ParameterSpec("lockstep_stall_limit", 2.0, "s of WALL-CLOCK time, simulation only: a lockstep step waits at "
                  "most this long for a participant's answer, then goes on without it (its simulated-time "
                  "watchdogs then trip as on the bed); a simulation setting, not a safety value", 0.05, 60.0),
    ParameterSpec("lockstep_startup_timeout", 30.0, "s of wall-clock time, simulation only: simulated time stays at "
                  "0 until every participant is on the graph, at most this long", 0.0, 600.0),
    ParameterSpec("lockstep_observers", ["recorder"], "simulation only: nodes that, when on the graph, must "
                  "subscribe the board state before simulated time starts (they record from t = 0)"),
    ParameterSpec("realtime_factor", 1.0, "simulation only: simulated s per wall-clock s the lockstep paces to "
                  "(0 = as fast as the host allows)", 0.0, 100.0),
    ParameterSpec("drive_heartbeat_period", 0.05, "s, drive's producer heartbeat (0x1017)", 0.01, 1.0),
    ParameterSpec("master_heartbeat_period", 0.05, "s, this master's heartbeat", 0.01, 1.0),
    ParameterSpec("heartbeat_timeout_factor", 3.0, "a heartbeat is lost after this many periods", 1.5, 10.0),
    ParameterSpec("rpdo_deadline", 0.02, "s, the drive faults without RPDO1 for this long (0x1400:5)", 0.002, 1.0),
    ParameterSpec("max_torque", 34.0, "N*m at the crank, command limit (0x6072)", 0.1, 1000.0),
    ParameterSpec("over_torque", 38.0, "N*m at the crank, measured torque fault limit (>= max_torque)", 0.1, 1000.0),
    ParameterSpec("over_speed", 2.5, "rad/s at the crank, velocity fault limit", 0.05, 50.0),
    ParameterSpec("following_window", 0.2, "rad, crank angle tracking window around /swingboard/setpoint", 0.001, 6.3),
    ParameterSpec("following_time", 0.1, "s, time outside the window before the fault", 0.0, 10.0),
    ParameterSpec("stale_hold_cycles", 2, "cycles the last feedback/command is held without TPDOs "
                  "(the bed: 2)", 0, 500),
    ParameterSpec("stale_fault_cycles", 20, "cycles without TPDOs before the stale-feedback fault", 1, 1000),
    ParameterSpec("enable_timeout", 1.0, "s, bound of the walk to Operation enabled", 0.05, 30.0),
    ParameterSpec("fault_reaction_timeout", 1.0, "s a fault reset waits for the drive to leave Fault reaction "
                  "active (CiA 402 resets from Fault only)", 0.01, 30.0),
    ParameterSpec("reset_check_time", 0.1, "s after the fault reset within which the drive must leave Fault",
                  0.005, 10.0),
    ParameterSpec("recover_window", 0.1, "s a recover request is judged over: refused only if a cause stays "
                  "present that long", 0.0, 10.0),
    ParameterSpec("emcy_decision_time", 0.01, "s an EMCY with its error register set waits for a statusword "
                  "saying fault or warning, with zero torque; then it is a fault", 0.001, 1.0),
    ParameterSpec("stale_reaction", "halt", "a stale or torque-off command while enabled: halt (bit 8, the drive "
                  "stops on 0x605D and holds powered) or quick_stop (0x605A)", choices=STALE_REACTIONS),
    ParameterSpec("quick_stop_deceleration", 4.0, "rad/s^2 at the crank, quick stop ramp (0x6085)", 0.1, 1000.0),
    ParameterSpec("drive_mode", "csp", "CiA 402 mode of operation (0x6060): csp = the drive closes position and "
                  "velocity loops on the controller's target + feed-forward, cst = the host closes every loop "
                  "(torque only), csv = the drive closes the velocity loop", choices=tuple(MODES_BY_NAME)),
    ParameterSpec("position_loop_gain", 20.0, "1/s, the drive's position loop in CSP (0x60FB:1)", 0.0, 1000.0),
    ParameterSpec("velocity_loop_gain", 15.0, "N*m/(rad/s) at the crank, the drive's velocity loop in CSP/CSV "
                  "and quick stop (0x60F9:1, written at the motor: / gear_ratio^2)", 0.0, 1000.0),
    ParameterSpec("velocity_loop_integral_time", 0.05, "s, integral time of that loop (0x60F9:2; 0 = none)",
                  0.0, 10.0),
    ParameterSpec("following_error_window", 0.1, "rad at the crank, the drive's own following error window in "
                  "CSP (0x6065; 0 = off)", 0.0, 6.3),
    ParameterSpec("following_error_timeout", 0.02, "s, time beyond that window before the drive faults (0x6066)",
                  0.0, 60.0),
    ParameterSpec("position_limit_min", 0.0, "rad at the crank, the drive's software position limit (0x607D:1); "
                  "min >= max = no limits", -1000.0, 1000.0),
    ParameterSpec("position_limit_max", 0.0, "rad at the crank, software position limit (0x607D:2)",
                  -1000.0, 1000.0),
    ParameterSpec("board_limit_flexion_deg", 0.0, "deg, the drive's software position limits from the board "
                  "envelope: the crank arc of the current stroke where the board stays below this flexion "
                  "(session range + margin; 0 = use position_limit_min/max)", 0.0, 90.0),
    ParameterSpec("board_limit_extension_deg", 0.0, "deg, ... and above minus this extension", 0.0, 90.0),
    ParameterSpec("command_hold_time", 0.5, "s, CSP: the drive holds the last target this long when the "
                  "TorqueCommand goes stale (a late host), then the brake; 0 = the brake at once", 0.0, 5.0),
    ParameterSpec("command_join_time", 0.1, "s, CSP: time constant of the critically damped join of the first "
                  "target after a stale spell or on enable to the target sent (no lunge; 0 = jump)", 0.0, 2.0),
    ParameterSpec("command_timeout", 0.02, "s, a TorqueCommand older than this gives zero torque", 0.001, 1.0),
    ParameterSpec("safety_timeout", 0.1, "s, a SafetyStatus older than this (or not advancing) = no torque",
                  0.005, 5.0),
    ParameterSpec("setpoint_timeout", 0.05, "s, TherapySetpoint freshness for the following window", 0.001, 5.0),
    ParameterSpec("linkage_config", "", "linkage design YAML; empty = swingboard_dynamics.default_config()"),
    ParameterSpec("patient_load_mass", -1.0, "kg of the simulated patient load; -1 = the design's load, "
                  "0 = none", -1.0, 50.0),
    ParameterSpec("patient_load_distance", 0.40, "m, simulated load's centre of mass from D along the rocker",
                  0.0, 2.0),
    ParameterSpec("initial_crank_angle", 0.0, "rad, crank angle of the simulated bed at power-up", -100.0, 100.0),
    ParameterSpec("joint_state_decimation", 10, "publish JointState every N BoardState messages (host "
                  "control periods: 25 Hz at the 4 ms default)", 1, 1000),
    ParameterSpec("realtime_priority", 0, "SCHED_FIFO priority of the cyclic and CAN receive threads "
                  "(0 = normal scheduling; needs CAP_SYS_NICE)", 0, 99),
    ParameterSpec("realtime_cpu", -1, "CPU the cyclic and CAN receive threads are pinned to (-1 = none); "
                  "in sim_can master and emulated drive then stall together", -1, 1023),
]
SPEC_BY_NAME = {spec.name: spec for spec in SPECS}
EVENT_PERIOD = 0.05
# s between two takes of the inputs while a request blocks the executor thread (a lockstep step
# waits for them: this bounds what the wait adds to a step).
INPUT_POLL = 0.0005
# s the ending driver waits, per publisher, for its readers to acknowledge what it published
FLUSH_TIMEOUT = 1.0
# What a lockstep step waits for: the answers of the participants to the last BoardState.
LOCKSTEP_INPUTS = (names.TORQUE_COMMAND, names.SETPOINT, names.SAFETY_STATUS)
# /clock: reliable (best-effort readers such as rclpy's TimeSource match it), the newest only.
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)


def installed_eds() -> str:
    from ament_index_python.packages import get_package_share_directory
    return os.path.join(get_package_share_directory("swingboard_driver"), "eds", "swingboard_drive.eds")


class DriverNode(LifecycleNode):
    def __init__(self, context=None, **kwargs):
        super().__init__(names.DRIVER, context=context, **kwargs)
        self.values = declare_parameters(self, SPECS)
        problem = check_paths(self.values)
        if problem:                 # refused at start, not only at configure
            raise ValueError(problem)
        try:
            self._safety_auth = StatusAuthenticator(key_from_parameter(self.values["safety_key_file"]))
        except SafetyKeyError as error:
            raise ValueError(str(error)) from None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._stack = None
        self._master: DriveMaster | None = None
        self._runner: CyclicRunner | None = None
        self._gate: CommandGate | None = None
        self._linkage = None
        self._cycle_count = 0
        self._wall_cycles = 0                # wall time: SYNC cycles, BoardState every control_period
        self._bus_sample = (time.monotonic(), 0, 0)
        self._sim_time = uses_sim_time(self)
        self._lockstep = False               # set at configure: simulated time and a simulated backend
        self._inputs = StepInputs(LOCKSTEP_INPUTS)
        self._latest: dict = {}              # lockstep: topic -> newest message, taken at the step
        self._taken: dict = {}               # lockstep: topic -> the message last handed to the gate
        self._activated = False
        self._clock_publisher = self.create_publisher(Clock, "/clock", CLOCK_QOS)
        self._board_publisher = self.create_publisher(BoardState, names.BOARD_STATE, qos.CONTROL)
        self._joint_publisher = self.create_publisher(JointState, names.JOINT_STATES, qos.CONTROL)
        self._diagnostics_publisher = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, 10)
        self._events_publisher = self.create_publisher(String, names.EVENTS, qos.STATUS)
        # The inputs (in lockstep: the participants' answers). A request that blocks the executor
        # thread (a transition's quick stop, a service waiting for the cyclic loop) takes them
        # itself while it waits (_take_inputs), so the lockstep steps still wait for the answers.
        # On wall time the cyclic thread takes them instead, every SYNC cycle, in arrival order
        # (_take_cycle_inputs; swingboard_common.intake): no executor round per message (250 + 250 +
        # 100 a second in the executor thread, which also held the GIL against the cycle), and a
        # message reaches the gate within a cycle of its arrival, blocked executor or not.
        intake = TakenByThread() if not self._sim_time else None
        inputs = ((TorqueCommand, names.TORQUE_COMMAND, self._on_torque_command, qos.CONTROL_LATEST),
                  (SafetyStatus, names.SAFETY_STATUS, self._on_safety_status, qos.STATUS),
                  (TherapySetpoint, names.SETPOINT, self._on_setpoint, qos.CONTROL_LATEST))
        self._input_subscriptions = tuple(
            self.create_subscription(kind, topic, taken_by_thread if intake else handler, profile, callback_group=intake)
            for kind, topic, handler, profile in inputs)
        self._cycle_inputs = tuple((subscription, handler) for subscription, (_, _, handler, _)
                                   in zip(self._input_subscriptions, inputs)) if intake else ()
        self._executor_stopped = False       # set once the context is gone: no input is taken any more
        self.create_service(Trigger, names.DRIVER_INIT, self._on_init)
        self.create_service(Trigger, names.DRIVER_ENABLE, self._on_enable)
        self.create_service(Trigger, names.DRIVER_HALT, self._on_halt)
        self.create_service(Trigger, names.DRIVER_RECOVER, self._on_recover)
        self.create_service(InjectFault, names.DRIVER_INJECT_FAULT, self._on_inject_fault)
        self.create_timer(1.0, self._publish_diagnostics)
        self.create_timer(EVENT_PERIOD, self._drain_events)
        if self.values["autostart"]:
            self.trigger_configure()
            if self._stack is not None:
                self.trigger_activate()

    # -- parameters -----------------------------------------------------------------------------
    def _on_set_parameters(self, parameters) -> SetParametersResult:
        result = validate_choices(SPEC_BY_NAME, parameters)
        if not result.successful:
            return result
        if self._stack is not None:
            return SetParametersResult(successful=False, reason="driver parameters apply at configure: "
                                       "deactivate and clean up the driver first")
        values = dict(self.values)
        values.update({p.name: p.value for p in parameters})
        problem = check_values(values)
        if problem:
            return SetParametersResult(successful=False, reason=problem)
        self.values = values
        return SetParametersResult(successful=True)

    # -- lifecycle --------------------------------------------------------------------------------
    def on_configure(self, state) -> TransitionCallbackReturn:
        v = self.values
        try:
            problem = check_values(v)
            if problem:
                raise ValueError(problem)
            description = configure_description(v)
            scaling = description.scaling()
            make_plant = dynamics_plant_factory(v["linkage_config"], v["patient_load_mass"],
                                                v["patient_load_distance"])
            settings = link_settings(v, scaling, make_plant.dynamics.linkage, description.node_id)
            self._linkage = make_plant.dynamics.linkage
            options = BackendOptions(v["backend"], v["can_interface"], v["can_channel"], v["can_bitrate"],
                                     v["allow_sim_fallback"], description.eds_path,
                                     candump_path(v),
                                     v["initial_crank_angle"], v["realtime_priority"], v["realtime_cpu"],
                                     can_host=v["can_host"], can_port=v["can_port"], description=description)
            if self._sim_time and v["backend"] == "socketcan" and not v["allow_sim_fallback"]:
                raise ValueError("use_sim_time is true but the backend is socketcan: the bed runs on wall time")
            if v["backend"] == "socketcan" and not v["allow_sim_fallback"] and not v["safety_key_file"]:
                raise ValueError(NO_KEY_ON_THE_BED)
            self._stack = open_stack(options, settings, scaling, make_plant)
            if not self._stack.simulated and not v["safety_key_file"]:
                raise ValueError(NO_KEY_ON_THE_BED)
            if self._sim_time and not self._stack.simulated:
                raise ValueError("use_sim_time is true but the backend is the real bed (socketcan): "
                                 "the bed runs on wall time")
            if self._stack.fallback_reason:
                self.get_logger().error(self._stack.fallback_reason)
                self._event(f"driver: {self._stack.fallback_reason}")
            self._stack.link.configure()
            self.get_logger().info(f"drive configured from {description.path}: {description.name}, node "
                                   f"{description.node_id}, units {description.units.source}, polarity {description.polarity}")
            for text in self._stack.link.configure_warnings if hasattr(self._stack.link, "configure_warnings") else []:
                self._event(f"driver: configure warning: {text}")
        except (BackendError, LinkError, ValueError, OSError) as error:
            self.get_logger().error(f"configure failed: {error}")
            self._release()
            return TransitionCallbackReturn.FAILURE
        self._gate = CommandGate(GateSettings(v["command_timeout"], v["safety_timeout"], v["setpoint_timeout"]))
        self._master = DriveMaster(self._stack.link, scaling, supervision(v), v["cycle_period"],
                                   mode=settings.mode)
        self._lockstep = self._sim_time and self._stack.simulated
        self._activated = False
        self._start_cycle()
        clock = (f"simulated time in lockstep, {self._cycles_per_step()} cycles per step of "
                 f"{self._step_ns() * 1e-6:g} ms, realtime factor {v['realtime_factor']:g}; time starts at activate"
                 if self._lockstep else "wall time")
        self.get_logger().info(f"configured: backend {self._stack.backend}"
                               f"{' (SIMULATED)' if self._stack.simulated else ''}, {clock}, drive disabled")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        if self._lockstep and not self._runner.stepping.is_set():
            # Simulated time starts now (once every participant is on the graph): the walk to
            # Operation enabled begins at the first cycle, at t = 0, the same in every run.
            self._master.request("enable")
            self._activated = True
            self.get_logger().info("active: simulated time starts; the drive walks to Operation enabled "
                                   "at its first cycle")
            return super().on_activate(state)
        ok, message = self._request("enable")
        if not ok:
            self.get_logger().error(f"activate refused: {message}")
            return TransitionCallbackReturn.FAILURE
        def settled():
            output = self._master.last_output
            return bool(self._master.faults) or output is not None and (
                output.drive_state == DriveState.OPERATION_ENABLED or output.inhibit_flags & INHIBIT_SAFETY_NOT_OK)

        if self._wait_for(settled, self.values["enable_timeout"] + 0.5) and not self._master.faults:
            if self._master.last_output.drive_state == DriveState.OPERATION_ENABLED:
                self.get_logger().info("active: drive in Operation enabled")
            else:
                self.get_logger().warning("active: no fresh OK safety status yet, the drive stays "
                                          "disabled (brake on) until one arrives")
            return super().on_activate(state)
        self.get_logger().error("activate failed: " + ("; ".join(self._master.faults.texts())
                                                       or "drive did not reach Operation enabled"))
        self._request("disable")
        return TransitionCallbackReturn.FAILURE

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self._stop_motion()
        return super().on_deactivate(state)

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        self._stop_motion()
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state) -> TransitionCallbackReturn:
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def _LifecycleNodeMixin__on_change_state(self, request, response):
        """``~/change_state``: an invalid request (a transition not registered in the current
        state, an unknown id) is answered ``success=False`` and logged; it never ends the driver.
        """
        try:
            return super()._LifecycleNodeMixin__on_change_state(request, response)
        except Exception as error:  # rclpy raises RCLError "Transition is not registered"
            state = self._state_machine.current_state[1]
            text = (f"change_state refused: transition id {request.transition.id}"
                    f"{' label ' + repr(request.transition.label) if request.transition.label else ''}"
                    f" is not valid in state {state!r} ({str(error).splitlines()[0] if str(error) else type(error).__name__})")
            self.get_logger().error(text)
            self._event(f"driver: {text}")
            response.success = False
            return response

    def destroy_node(self):
        # The process ends (SIGINT/SIGTERM/SIGHUP: run_node's finish_first leaves the context up):
        # the crank is stopped first and its steps still go out. While the context lives the
        # answers are taken as in any blocking request (a participant that is ending too is left
        # out after the stall limit); without it nothing can take them.
        if not self.context.ok():
            self._stop_taking_inputs()
        self._stop_motion()
        self._release()
        self._flush_record()
        super().destroy_node()

    def _flush_record(self) -> None:
        """Before the publishers go: wait (at most ``FLUSH_TIMEOUT`` s each) until every reader has
        acknowledged what they published, so the last board states reach the recorder (without
        it, one lockstep run lost its very last board state: the process ended right after it)."""
        if not self.context.ok():
            return
        for publisher in (self._board_publisher, self._joint_publisher, self._events_publisher):
            try:
                publisher.wait_for_all_acked(Duration(seconds=FLUSH_TIMEOUT))
            except Exception:        # the context went meanwhile
                return

    def _stop_motion(self):
        """Quick stop (if powered), then disabled; bounded by the quick-stop time on the bed's
        clock (simulated time in lockstep, where the steps go on with the participants' answers
        meanwhile: :meth:`_wait_for` takes them)."""
        if self._master is None or not (self._runner and self._runner.running):
            return
        self._request("disable")
        output = self._master.last_output
        velocity = abs(output.crank_velocity) if output else 0.0

        def stopped():
            output = self._master.last_output if self._master is not None else None
            return output is not None and output.drive_state not in POWERED

        if self._wait_for(stopped, velocity / self.values["quick_stop_deceleration"] + 1.0):
            self.get_logger().info(f"torque off: drive {self._master.last_output.drive_state.name}")
        else:
            self.get_logger().error("the drive did not leave Operation enabled / Quick stop in time")

    def _wait_for(self, done, seconds: float, wall_clock: bool = False) -> bool:
        """Wait in the executor thread until ``done()``, at most ``seconds``; True if it came true.

        Meanwhile the inputs are taken here (:meth:`_take_inputs`): the executor that would take
        them is blocked in this request. The bound is on the bed's clock: in lockstep simulated
        time (unless ``wall_clock``), also bounded in wall-clock time (the stall limit twice plus
        the time at a real-time factor of 0.1, for a simulation that stalls); else wall time.
        """
        simulated = self._lockstep and not wall_clock
        wall_deadline = time.monotonic() + seconds + (
            2.0 * self.values["lockstep_stall_limit"] + 10.0 * seconds if simulated else 0.0)
        runner = self._runner
        sim_deadline = runner.sim_ns + round(seconds * 1e9) if simulated else None
        while not done():
            if time.monotonic() > wall_deadline or not (runner and runner.running):
                return False
            if sim_deadline is not None and runner.sim_ns > sim_deadline:
                return False
            self._take_inputs()
            time.sleep(INPUT_POLL)
        return True

    def _take_inputs(self) -> None:
        """Take every queued input message and handle it as the executor would (executor thread,
        while a request blocks it; never once the process is ending)."""
        if self._executor_stopped or self._cycle_inputs:
            return                           # wall time: the cyclic thread takes them
        for subscription in self._input_subscriptions:
            try:
                with subscription.handle:
                    while (taken := subscription.handle.take_message(subscription.msg_type, False)) is not None:
                        subscription.callback(taken[0])
            except Exception:            # the context shut down under the request: the process ends
                if self.context.ok():
                    raise
                self._stop_taking_inputs()
                return

    def _stop_taking_inputs(self) -> None:
        """The context is gone: no input is taken any more, so in lockstep the steps go on
        without the participants' answers (they are never waited for again)."""
        self._executor_stopped = True
        self._inputs.leave_out(LOCKSTEP_INPUTS)

    def _start_cycle(self, resume_ns: int | None = None):
        """Start the cyclic thread; in lockstep ``resume_ns`` continues simulated time there."""
        v = self.values
        if self._lockstep:
            self._runner = LockstepRunner(self._first_step, self._step, self._step_ns(), self._inputs,
                                          v["lockstep_stall_limit"], v["realtime_factor"], self._participants_ready,
                                          v["lockstep_startup_timeout"], self._on_missing,
                                          realtime_priority=v["realtime_priority"], realtime_cpu=v["realtime_cpu"],
                                          start_ns=resume_ns)
        else:
            self._runner = CyclicRunner(self._cycle, v["cycle_period"], realtime_priority=v["realtime_priority"],
                                        realtime_cpu=v["realtime_cpu"])
        self._runner.start()

    # -- lockstep (simulated time) ------------------------------------------------------------------
    def _cycle_ns(self) -> int:
        return round(self.values["cycle_period"] * 1e9)

    def _cycles_per_step(self) -> int:
        return max(1, round(self.values["control_period"] / self.values["cycle_period"]))

    def _step_ns(self) -> int:
        return self._cycles_per_step() * self._cycle_ns()

    def _participants_ready(self) -> bool:
        """Simulated time starts once the driver is activated and every participant is on the graph:
        each lockstep input has a publisher and the board state its subscribers."""
        if not self._activated:
            return False
        publishers = all(self.count_publishers(topic) > 0 for topic in LOCKSTEP_INPUTS)
        if not publishers or self._board_publisher.get_subscription_count() < len(LOCKSTEP_INPUTS):
            return False
        # Observers (the recorder) on the graph record from t = 0: their subscription must be there.
        present = set(self.get_node_names())
        subscribers = {info.node_name for info in self.get_subscriptions_info_by_topic(names.BOARD_STATE)}
        return all(any(name == node or name.startswith(node + "_") for name in subscribers)   # or its intake node
                   for node in self.values["lockstep_observers"] if node in present)

    def _on_missing(self, topics: list, step: int):
        text = (f"driver: lockstep: no {', '.join(topics)} answering t = {step * 1e-9:.3f} s within "
                f"{self.values['lockstep_stall_limit']:g} s (wall clock): simulated time goes on without it")
        self._master.events.put(text)

    def _feed_gate(self, now: float):
        """Hand the newest answers to the gate, received at the step's simulated time ``now``."""
        for topic, message in list(self._latest.items()):
            if self._taken.get(topic) is message:
                continue
            self._taken[topic] = message
            stamp = _seconds(message.header.stamp)
            if topic == names.TORQUE_COMMAND:
                self._gate.update_command(message.torque, now, stamp, message.torque_off,
                                          message.crank_angle_target, message.crank_velocity_feedforward)
            elif topic == names.SAFETY_STATUS:
                self._gate.update_safety(message.level, message.stop_category, message.sequence, now, stamp)
            else:
                self._gate.update_setpoint(message.crank_angle, now, stamp)

    def _first_step(self, t_ns: int):
        now = t_ns * 1e-9
        self._stack.begin_lockstep(now)
        self._feed_gate(now)
        output = self._master.cycle(now, self._gate.evaluate(now, now))
        self._stack.after_cycle(now)
        self._publish_step(output, t_ns)

    def _step(self, t_ns: int, next_ns: int):
        """The drive cycles from ``t_ns`` to ``next_ns`` with the answers to ``t_ns`` (zero-order hold
        of the torque over the step), then the state at ``next_ns``."""
        self._feed_gate(t_ns * 1e-9)
        cycle_ns = self._cycle_ns()
        output = None
        for cycle in range(1, self._cycles_per_step() + 1):
            now = (t_ns + cycle * cycle_ns) * 1e-9
            output = self._master.cycle(now, self._gate.evaluate(now, now))
            self._stack.after_cycle(now)
        self._publish_step(output, next_ns)

    def _publish_step(self, output, t_ns: int):
        clock = Clock()
        to_stamp(clock.clock, t_ns)
        try:
            self._clock_publisher.publish(clock)      # /clock first: the answers are stamped with it
            self._publish_board_state(output, clock.clock)
        except Exception:
            if self.context.ok():
                raise

    def _release(self):
        if self._runner is not None:
            self._runner.stop()
            if isinstance(self._runner, LockstepRunner):
                # What the record must hold: every board state published, one per step from t = 0.
                self.get_logger().info(f"lockstep ended at simulated t = {self._runner.sim_ns * 1e-9:.3f} s: "
                                       f"{self._cycle_count} board states published")
            self._runner = None
        if self._stack is not None:
            self._stack.close()
            self._stack = None
        self._master = None
        self._latest.clear()
        self._taken.clear()
        self._inputs = StepInputs(LOCKSTEP_INPUTS)

    # -- the cycle (cyclic thread) ------------------------------------------------------------------
    def _cycle(self, now: float):
        self._take_cycle_inputs()
        output = self._master.cycle(now, self._gate.evaluate(now, time.time()))
        self._wall_cycles += 1
        if self._wall_cycles % self._cycles_per_step():
            return                   # the host loop runs at control_period; the drive's SYNC at every cycle
        try:
            self._publish_board_state(output)
        except Exception:
            if self.context.ok():
                raise
            # SIGINT/SIGTERM shut the context down under this thread: keep cycling (the drive
            # stays supervised and gets stopped by destroy_node), stop publishing.

    def _take_cycle_inputs(self):
        """Wall time (cyclic thread): hand every message waiting in the input subscriptions to its
        handler, in order; never once the process is ending."""
        if self._executor_stopped:
            return
        for subscription, handler in self._cycle_inputs:
            try:
                with subscription.handle:
                    while (taken := subscription.handle.take_message(subscription.msg_type, False)) is not None:
                        handler(taken[0])
            except Exception:                # the context shut down under this thread: the process ends
                if self.context.ok():
                    raise
                self._executor_stopped = True
                return

    def _publish_board_state(self, output, stamp=None):
        stamp = self.get_clock().now().to_msg() if stamp is None else stamp
        msg = BoardState()
        msg.header.stamp = stamp
        msg.header.frame_id = names.FRAME_GROUND
        msg.crank_angle = output.crank_angle
        msg.crank_velocity = output.crank_velocity
        msg.crank_acceleration = output.crank_acceleration
        try:
            board = board_kinematics(self._linkage, output.crank_angle, output.crank_velocity,
                                     output.crank_acceleration)
        except ValueError:
            board = None                      # the linkage cannot close there: leave the board fields 0
        if board is not None:
            msg.rocker_angle = board.rocker_angle
            msg.rocker_velocity = board.rocker_velocity
            msg.board_angle = board.board_angle
            msg.board_point_position.x, msg.board_point_position.y = map(float, board.board_point_position)
            msg.board_point_velocity.x, msg.board_point_velocity.y = map(float, board.board_point_velocity)
            msg.board_point_acceleration.x, msg.board_point_acceleration.y = map(float, board.board_point_acceleration)
        msg.measured_torque = output.measured_torque
        msg.commanded_torque = output.commanded_torque
        msg.drive_state = int(output.drive_state)
        msg.fault_flags = output.fault_flags
        msg.last_emcy_code = output.last_emcy_code
        msg.inhibit_flags = output.inhibit_flags
        msg.simulated = self._stack.simulated
        msg.drive_mode = output.mode_display
        msg.crank_angle_target = output.target_crank_angle
        self._board_publisher.publish(msg)
        self._cycle_count += 1
        if self._cycle_count % self.values["joint_state_decimation"] == 0:
            joint = JointState()
            joint.header.stamp = stamp
            joint.header.frame_id = names.FRAME_GROUND
            joint.name = [names.CRANK_JOINT]
            joint.position = [output.crank_angle]
            joint.velocity = [output.crank_velocity]
            joint.effort = [output.measured_torque]
            self._joint_publisher.publish(joint)

    # -- subscriptions (executor thread): latest values only --------------------------------------
    # In lockstep the newest message is kept for the step (received = the step's simulated time)
    # and counted as the participant's answer; on wall time it goes to the gate at once.
    def _lockstep_input(self, topic: str, msg, usable: bool) -> bool:
        if not self._lockstep:
            return False
        stamp = stamp_ns(msg.header.stamp)
        latest = self._latest.get(topic)
        # The newest by stamp (of equal stamps the later one, one publisher's order), never an
        # older message that happened to arrive last: the step takes the same answer in every run.
        # A kept stamp beyond the present step is implausible and gives way to any later message.
        kept = stamp_ns(latest.header.stamp) if latest is not None else None
        if usable and (kept is None or stamp >= kept or kept > getattr(self._runner, "sim_ns", kept)):
            self._latest[topic] = msg
        self._inputs.note(topic, stamp)
        return True

    def _on_torque_command(self, msg: TorqueCommand):
        # A NaN torque zeroes torque (command_gate).
        if self._gate is None or self._lockstep_input(names.TORQUE_COMMAND, msg, True):
            return
        self._gate.update_command(msg.torque, time.monotonic(), _seconds(msg.header.stamp), msg.torque_off,
                                  msg.crank_angle_target, msg.crank_velocity_feedforward)

    def _on_safety_status(self, msg: SafetyStatus):
        if not self._safety_auth.accept_safety(msg):      # forged or replayed: not from our monitor
            if self._safety_auth.rejected == 1:
                self.get_logger().error("a SafetyStatus that is not authentic was ignored (reported once)")
                self._event("driver: a SafetyStatus that is not authentic was ignored (reported once)")
            return
        if self._gate is None or self._lockstep_input(names.SAFETY_STATUS, msg, True):
            return
        self._gate.update_safety(msg.level, msg.stop_category, msg.sequence, time.monotonic(),
                                 _seconds(msg.header.stamp))

    def _on_setpoint(self, msg: TherapySetpoint):
        usable = math.isfinite(msg.crank_angle)
        if self._gate is None or self._lockstep_input(names.SETPOINT, msg, usable):
            return
        if usable:
            self._gate.update_setpoint(msg.crank_angle, time.monotonic(), _seconds(msg.header.stamp))

    # -- services ------------------------------------------------------------------------------
    def _request(self, kind: str, timeout: float = 1.0) -> tuple[bool, str]:
        """Hand ``kind`` to the cyclic loop and wait for its answer (executor thread).

        The cyclic loop answers at its next cycle; in lockstep that is the next step, which waits
        for the participants' answers (taken meanwhile by :meth:`_wait_for`: simulated time never
        runs ahead of them), at most the stall limit.
        """
        if self._master is None or not (self._runner and self._runner.running):
            return False, "driver not configured (or its cycle stopped)"
        if self._lockstep and not self._runner.stepping.is_set():
            self._master.request(kind)
            return True, f"{kind}: applied at the first step of simulated time"
        future = self._master.request(kind)
        if self._lockstep:
            timeout += self.values["lockstep_stall_limit"]
        if self._wait_for(future.done, timeout, wall_clock=True):
            return future.result()
        return False, f"{kind}: no answer from the cyclic loop within {timeout:g} s"

    def _on_init(self, request, response):
        response.success, response.message = self._init()
        return response

    def _init(self) -> tuple[bool, str]:
        if self._master is None:
            return False, "driver not configured"
        output = self._master.last_output
        if output is not None and output.drive_state in POWERED:
            return False, "the drive is enabled: halt it first"
        resume_ns = self._runner.sim_ns + self._step_ns() if self._lockstep else None
        self._runner.stop()
        if self._lockstep and self._runner.stepping.is_set():
            self._stack.end_lockstep()               # the SDO bring-up needs the receive threads
        try:
            self._stack.link.configure()
        except LinkError as error:
            self._start_cycle(resume_ns)
            return False, f"init failed: {error}"
        self._master = DriveMaster(self._stack.link, self._master.scaling, self._master.supervision,
                                   self._master.cycle_period)
        self._start_cycle(resume_ns)
        return True, "drive reset and configured (NMT reset, SDO), disabled"

    def _on_enable(self, request, response):
        if self._master is None:
            response.success, response.message = False, "driver not configured"
            return response
        if self._state_id() != 3:                            # lifecycle PRIMARY_STATE_ACTIVE
            response.success, response.message = False, "driver not active: activate it first"
            return response
        response.success, response.message = self._request("enable")
        return response

    def _on_inject_fault(self, request, response):
        """An InjectFault request (the fault as an enum); refused unless enabled and on sim_can."""
        if not self.values["fault_injection"]:
            response.success, response.message = False, "fault injection is off (parameter fault_injection)"
            return response
        stack = self._stack
        try:
            command = fault_injection.request_command(request.fault, request.emcy_code, request.frames,
                                                      request.patient_torque)
            response.message = fault_injection.apply(
                command, stack.emulator if stack else None, stack.bus if stack else None,
                stack.link.settings.drive_node_id if stack else 0)
            response.success = True
            self.get_logger().warn(f"fault injected: {response.message}")
            self._event(f"driver: fault injected: {response.message}")
        except fault_injection.InjectionError as error:
            response.success, response.message = False, str(error)
        return response

    def _on_halt(self, request, response):
        response.success, response.message = self._request("halt")
        return response

    def _on_recover(self, request, response):
        s = self._master.supervision if self._master is not None else None
        timeout = 1.0 + (s.recover_window + s.fault_reaction_timeout + s.reset_check_time if s else 0.0)
        ok, message = self._request("recover", timeout)
        if ok:
            def left_fault():
                output = self._master.last_output
                return bool(self._master.faults) or output is not None and output.drive_state not in (
                    DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE)

            if not self._wait_for(left_fault, 0.5):
                ok, message = False, "recover: the drive stays in Fault after the fault reset"
            elif self._master.faults:
                ok, message = False, "recover failed: " + "; ".join(self._master.faults.texts())
        response.success, response.message = ok, message
        return response

    def _state_id(self) -> int:
        return self._state_machine.current_state[0]

    # -- events and diagnostics --------------------------------------------------------------------
    def _drain_events(self):
        if self._master is None:
            return
        while not self._master.events.empty():
            text = self._master.events.get_nowait()
            self.get_logger().warning(text)
            self._event(text)
        if self._runner is not None and self._runner.error is not None:
            self.get_logger().error(f"the cyclic loop died: {self._runner.error}")
            self._event(f"driver: the cyclic loop died: {self._runner.error}")
            self._runner.error = None

    def _event(self, text: str):
        self._events_publisher.publish(String(data=text))

    def _publish_diagnostics(self):
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = diagnostics(self)
        self._diagnostics_publisher.publish(array)


def diagnostics(node: DriverNode) -> list[DiagnosticStatus]:
    """The driver's DiagnosticStatus entries (cycle timing, bus, drive state, fault history)."""
    def status(name, level, message, values):
        return DiagnosticStatus(name=f"driver: {name}", hardware_id=names.DRIVER, level=level, message=message,
                                values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    stack, master, runner = node._stack, node._master, node._runner
    if stack is None or master is None or runner is None:
        return [status("drive state", DiagnosticStatus.WARN, "not configured", {})]
    lockstep = isinstance(runner, LockstepRunner)
    timing = runner.summary() if lockstep else runner.stats.summary()
    period = node.values["cycle_period"]
    now = time.monotonic()
    link = stack.link
    since, frames, bits = node._bus_sample
    elapsed = max(now - since, 1e-6)
    total_frames = link.frames_sent + link.frames_received
    frames_per_s, bus_load = (total_frames - frames) / elapsed, (link.bits - bits) / elapsed / node.values["can_bitrate"]
    node._bus_sample = (now, total_frames, link.bits)
    output = master.last_output
    faults = master.faults
    state_level = DiagnosticStatus.ERROR if faults else (
        DiagnosticStatus.WARN if stack.fallback_reason else DiagnosticStatus.OK)
    state_message = "; ".join(filter(None, [stack.fallback_reason] + (faults.texts() if faults else [
        output.drive_state.name if output else "no cycle yet"])))
    return [
        status("cycle timing", DiagnosticStatus.OK, f"lockstep on simulated time t = {timing['sim_time']:.3f} s, "
               f"realtime factor {timing['realtime_factor']:.2f}, {timing['stalls']} steps without a participant, "
               f"step work p99 {timing['work_p99'] * 1e6:.0f} us",
               dict(period=period, control_period=node._step_ns() * 1e-9, **{k: f"{v:.6g}" for k, v in timing.items()}))
        if lockstep else
        status("cycle timing", DiagnosticStatus.OK if timing["on_time_fraction"] > 0.9 else DiagnosticStatus.WARN,
               f"work p99 {timing['work_p99'] * 1e6:.0f} us, {timing['on_time_fraction'] * 100:.1f} % on time",
               dict(period=period, **{k: f"{v:.6g}" for k, v in timing.items()})),
        status("bus", DiagnosticStatus.OK, f"{frames_per_s:.0f} frames/s, load {bus_load * 100:.1f} %",
               dict(backend=stack.backend, simulated=stack.simulated, frames_per_s=f"{frames_per_s:.0f}",
                    bus_load=f"{bus_load:.3f}", frames_sent=link.frames_sent, frames_received=link.frames_received,
                    bus_state=master.bus_state,
                    warnings="; ".join(text for _, text in list(master.warnings)[-3:]))),
        status("drive state", state_level, state_message,
               dict(drive_state=output.drive_state.name if output else "UNKNOWN", intent=master.intent.value,
                    fault_flags=faults.flags, inhibit_flags=output.inhibit_flags if output else 0,
                    last_emcy=f"0x{output.last_emcy_code:04X}" if output else "0x0000",
                    simulated=stack.simulated, fallback=stack.fallback_reason or "")),
        status("fault history", DiagnosticStatus.OK, f"{len(faults.history)} events",
               {f"{i}": f"{t:.3f} {what} {name} {text}" for i, (t, what, name, text) in
                enumerate(list(faults.history)[-10:])}),
    ]


def check_paths(v: dict) -> str | None:
    """The path parameters: ``drive_description`` a readable regular file (a bare name in the
    installed descriptions' directory), ``linkage_config`` empty or a readable regular file,
    ``candump_log`` empty or a file path inside ``run_directory`` (symlinks resolved) whose
    directory exists and that is not something other than a regular file; the reason, or None.
    """
    description = v["drive_description"]
    if not description:
        return "drive_description is empty: name a file of config/drives (e.g. swingboard_emulated.yaml)"
    path = resolve_description(description)
    if not os.path.isfile(path) or not os.access(path, os.R_OK):
        return f"drive_description {description!r}: {path} is not a readable regular file"
    for name in ("linkage_config",):
        path = v[name]
        if path and not os.path.isfile(path):
            return f"{name} {path!r} is not a regular file"
        if path and not os.access(path, os.R_OK):
            return f"{name} {path!r} is not readable"
    log = v["candump_log"]
    if log:
        base = os.path.realpath(v["run_directory"] or os.getcwd())
        target = os.path.realpath(os.path.join(base, log))
        if os.path.commonpath([base, target]) != base or target == base:
            return (f"candump_log {log!r} is outside the run directory {base} (the driver writes only "
                    f"there)")
        if os.path.lexists(target) and not os.path.isfile(target):
            return f"candump_log {log!r} exists and is not a regular file"
        if not os.path.isdir(os.path.dirname(target)):
            return f"candump_log {log!r}: directory {os.path.dirname(target)} does not exist"
    return None


NO_KEY_ON_THE_BED = ("the real bed (backend socketcan) needs safety_key_file: without the bed's key any process "
                     "on the ROS domain could send SafetyStatus OK (swingboard-session creates the key; "
                     "an empty safety_key_file is for the simulated bed only)")


def check_values(v: dict) -> str | None:
    """Cross-parameter rules; the reason a set of values is refused, or None."""
    problem = check_paths(v)
    if problem:
        return problem
    if v["can_interface"] not in CAN_INTERFACES:
        return f"can_interface {v['can_interface']!r} is not one of {', '.join(CAN_INTERFACES)}"
    basics = _description_basics(resolve_description(v["drive_description"]))
    if basics and basics.get("node_id") == v["master_node_id"]:
        return (f"master_node_id and the drive's node id (drive_description {v['drive_description']}) are both "
                f"{v['master_node_id']}: they must differ")
    if basics and isinstance(basics.get("bitrate"), int) and basics["bitrate"] != v["can_bitrate"]:
        return (f"can_bitrate {v['can_bitrate']} differs from the drive description's bitrate {basics['bitrate']} "
                f"(drive_description {v['drive_description']})")
    if v["can_interface"] == "socketcand" and not _loopback(v["can_host"]):
        return f"can_host {v['can_host']!r} is not a loopback address: CAN stays on this machine"
    if v["over_torque"] < v["max_torque"]:
        return f"over_torque ({v['over_torque']} N*m) must be >= max_torque ({v['max_torque']} N*m)"
    if v["stale_fault_cycles"] <= v["stale_hold_cycles"]:
        return "stale_fault_cycles must be > stale_hold_cycles"
    if v["rpdo_deadline"] <= 2 * v["cycle_period"]:
        return f"rpdo_deadline ({v['rpdo_deadline']} s) must exceed two cycle periods"
    cycles = v["control_period"] / v["cycle_period"]
    if cycles < 1.0 - 1e-9 or abs(cycles - round(cycles)) > 1e-6:
        return (f"control_period ({v['control_period']} s) must be a whole multiple of cycle_period "
                f"({v['cycle_period']} s)")
    return None


def candump_path(v: dict) -> str:
    """Where the candump log goes: ``candump_log`` taken from ``run_directory``; "" = no log."""
    if not v["candump_log"]:
        return ""
    return os.path.realpath(os.path.join(v["run_directory"] or os.getcwd(), v["candump_log"]))


def position_limits(v: dict, linkage):
    """0x607D from the parameters: from the board envelope (a callable of the crank angle at
    configure), else the explicit crank limits, else None (off)."""
    if v["board_limit_flexion_deg"] > 0.0 and v["board_limit_extension_deg"] > 0.0:
        flexion, extension = math.radians(v["board_limit_flexion_deg"]), math.radians(v["board_limit_extension_deg"])
        return lambda crank_angle: crank_limits_for_board_envelope(linkage, crank_angle, flexion, extension)
    if v["position_limit_min"] < v["position_limit_max"]:
        return (v["position_limit_min"], v["position_limit_max"])
    return None


def _description_basics(path: str) -> dict | None:
    """Node id and bitrate of a description file, for the checks at set time (the whole file is
    validated at configure); None if it cannot be read as one."""
    import yaml
    try:
        with open(path, encoding="utf-8") as stream:
            drive = (yaml.safe_load(stream) or {}).get("drive")
    except (OSError, yaml.YAMLError, AttributeError):
        return None
    return drive if isinstance(drive, dict) else None


def _loopback(host: str) -> bool:
    import ipaddress
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def configure_description(v: dict):
    """The drive description of the parameters, checked against them (ValueError with the reason)."""
    description = load_description(resolve_description(v["drive_description"]))
    if description.node_id == v["master_node_id"]:
        raise ValueError(f"master_node_id and the drive's node id ({description.path}) are both "
                         f"{description.node_id}: they must differ")
    if description.bitrate != v["can_bitrate"]:
        raise ValueError(f"can_bitrate {v['can_bitrate']} differs from the drive description's bitrate "
                         f"{description.bitrate} ({description.path})")
    per_mille = v["max_torque"] / abs(description.scaling().crank_torque_per_mille)
    if per_mille > 32767:
        raise ValueError(f"max_torque {v['max_torque']} N*m is {per_mille:.0f} per mille of rated torque, "
                         "beyond 0x6072's range")
    return description


def link_settings(v: dict, scaling: DriveScaling, linkage=None, drive_node_id: int = 2) -> LinkSettings:
    return LinkSettings(drive_node_id=drive_node_id, master_node_id=v["master_node_id"],
                        cycle_period=v["cycle_period"], drive_heartbeat_period=v["drive_heartbeat_period"],
                        master_heartbeat_period=v["master_heartbeat_period"],
                        heartbeat_timeout_factor=v["heartbeat_timeout_factor"], rpdo_deadline=v["rpdo_deadline"],
                        max_torque_per_mille=round(v["max_torque"] / abs(scaling.crank_torque_per_mille)),
                        quick_stop_deceleration=v["quick_stop_deceleration"],
                        max_crank_speed_rpm=v["over_speed"] * 60.0 / (2.0 * math.pi),
                        mode=MODES_BY_NAME[v["drive_mode"]], position_gain=v["position_loop_gain"],
                        velocity_gain=v["velocity_loop_gain"], velocity_integral_time=v["velocity_loop_integral_time"],
                        following_error_window=v["following_error_window"],
                        following_error_timeout=v["following_error_timeout"],
                        position_limits=position_limits(v, linkage))


def supervision(v: dict) -> Supervision:
    return Supervision(max_torque=v["max_torque"], over_torque=v["over_torque"], over_speed=v["over_speed"],
                       following_window=v["following_window"], following_time=v["following_time"],
                       stale_hold_cycles=v["stale_hold_cycles"], stale_fault_cycles=v["stale_fault_cycles"],
                       enable_timeout=v["enable_timeout"],
                       heartbeat_timeout=v["drive_heartbeat_period"] * v["heartbeat_timeout_factor"],
                       command_hold_time=v["command_hold_time"],
                       fault_reaction_timeout=v["fault_reaction_timeout"], reset_check_time=v["reset_check_time"],
                       recover_window=v["recover_window"], emcy_decision_time=v["emcy_decision_time"],
                       stale_reaction=v["stale_reaction"],
                       hold_deceleration=v["quick_stop_deceleration"], join_time=v["command_join_time"])



def _seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def _make_driver() -> DriverNode:
    node = DriverNode()
    # The executor thread takes the GIL too: if the host preempted it while holding the GIL,
    # the real-time cycle would wait behind it (priority inversion), so it runs real-time, lower.
    make_current_thread_realtime(max(0, node.values["realtime_priority"] - 1))
    return node


def main(args=None):
    """The ``driver`` executable (swingboard_common.entry.run_node): on SIGINT/SIGTERM/SIGHUP its
    context stays up until the crank is stopped, so the stop is published (``finish_first``)."""
    return run_node(_make_driver, args, finish_first=True)
