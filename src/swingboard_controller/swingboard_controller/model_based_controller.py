"""One control cycle of the bed: the control law, the patient-load identification and the
resistance detector wired together (plain Python, no rclpy; the controller node and the bench
both drive this class).

Per measured board state:

1. :class:`~swingboard_controller.control_law.ControlLaw` computes the torque from the reference
   with the feed-forward model of the current patient load (nominal, or the estimate when
   adaptation is enabled).
2. The interaction torque (applied minus the current model's torque at the measured motion) feeds
   the :class:`~swingboard_controller.interaction.InteractionDetector`.
3. The sample feeds the :class:`~swingboard_controller.load_identification.LoadIdentifier`, except
   while torque is off, the command is saturated, or the patient resists (resistance is not load).
4. Every ``adaptation_period`` the estimate, if physical, becomes the feed-forward model.

Where the loop is closed follows the drive's mode of operation (BoardState.drive_mode, CiA 402
0x6061): in CST (10) the host law runs in its configured ``mode`` (normally ``ff_pid``, the
paper's scheme); in CSP (8) and CSV (9) the drive closes the position/velocity loops on the
reference, so the command is the torque feed-forward alone (law mode ``ff_only``) unless
``outer_correction`` keeps the host PID as an outer correction on top of the drive's loops.
Mode changes go through :meth:`ControlLaw.set_mode` (bumpless).
"""
from __future__ import annotations

from typing import NamedTuple

from swingboard_dynamics import PatientLoad

from .control_law import ControlLaw, ControlOutput, ControlSettings, MeasuredState, PidGains, Reference
from .interaction import InteractionDetector, InteractionSettings, InteractionStatus
from .load_identification import IdentificationSettings, LoadEstimate, LoadIdentifier

INTERACTION_SOURCES = ("measured", "commanded")
DRIVE_MODE_CSP, DRIVE_MODE_CSV, DRIVE_MODE_CST = 8, 9, 10     # CiA 402 0x6061 (= BoardState.DRIVE_MODE_*)


class BoardSample(NamedTuple):
    """One measured board state, SI at the crank.

    Attributes
    ----------
    stamp : float
        s, measurement time.
    crank_angle, crank_velocity, crank_acceleration : float
        rad, rad/s, rad/s^2.
    measured_torque : float
        N*m, the drive's measured torque through the reducer.
    commanded_torque : float
        N*m, the torque the driver applied this cycle.
    """

    stamp: float
    crank_angle: float
    crank_velocity: float
    crank_acceleration: float
    measured_torque: float
    commanded_torque: float


class CycleResult(NamedTuple):
    """The command and what was learned this cycle."""

    output: ControlOutput
    interaction: InteractionStatus | None      # None while torque is off
    model_updated: bool = False                # the feed-forward model took a new load estimate


class ModelBasedController:
    """Feed-forward + PID with patient-load adaptation and resistance detection.

    Parameters
    ----------
    dynamics : swingboard_dynamics.LinkageDynamics
        The linkage model (its own load is ignored; ``load`` is the patient load).
    load : swingboard_dynamics.PatientLoad
        Nominal patient load (the configured head or arm load).
    gains, settings, mode :
        See :class:`~swingboard_controller.control_law.ControlLaw`.
    identification : IdentificationSettings
    interaction : InteractionSettings
    adaptation_enabled : bool
        Use the load estimate in the feed-forward.
    adaptation_period : float
        s, how often the estimate is moved into the feed-forward model.
    interaction_source : str
        "measured" (drive's measured torque) or "commanded" (the torque the driver applied).
    """

    def __init__(self, dynamics, load: PatientLoad, gains: PidGains, settings: ControlSettings,
                 mode: str = "ff_pid", identification: IdentificationSettings | None = None,
                 interaction: InteractionSettings | None = None, adaptation_enabled: bool = False,
                 adaptation_period: float = 0.1, interaction_source: str = "measured",
                 outer_correction: bool = False):
        if interaction_source not in INTERACTION_SOURCES:
            raise ValueError(f"interaction_source {interaction_source!r} is not one of "
                             f"{', '.join(INTERACTION_SOURCES)}")
        if not adaptation_period > 0.0:
            raise ValueError(f"adaptation_period must be > 0, got {adaptation_period}")
        self.unloaded = dynamics.with_load(None)
        self.nominal_load = load
        self.law = ControlLaw(dynamics.with_load(load), gains, settings, mode)
        self.identifier = LoadIdentifier(self.unloaded, dynamics.load_regressor, load,
                                         identification or IdentificationSettings())
        self.detector = InteractionDetector(interaction or InteractionSettings())
        self.adaptation_enabled = adaptation_enabled
        self.adaptation_period = adaptation_period
        self.interaction_source = interaction_source
        self.model_load = load
        self._last_adaptation = None
        self.host_mode = mode                      # the law's mode when the host closes the loop (CST)
        self.outer_correction = outer_correction
        self.drive_mode = DRIVE_MODE_CST

    def law_mode(self, drive_mode: int | None = None) -> str:
        """The law mode for ``drive_mode`` (default: the last one seen)."""
        drive_mode = self.drive_mode if drive_mode is None else drive_mode
        if drive_mode in (DRIVE_MODE_CSP, DRIVE_MODE_CSV) and not self.outer_correction:
            return "ff_only"
        return self.host_mode

    def configure_modes(self, host_mode: str | None = None, outer_correction: bool | None = None,
                        drive_mode: int | None = None) -> bool:
        """Set the host law mode, the outer-correction switch and/or the drive's mode of operation;
        the law follows bumplessly. True when the law's mode changed. A drive mode other than
        CSP/CSV (0 = not reported yet, or CST) counts as CST: the host then closes the loop."""
        if host_mode is not None:
            self.law._check_mode(host_mode)
            self.host_mode = host_mode
        if outer_correction is not None:
            self.outer_correction = outer_correction
        if drive_mode is not None:
            self.drive_mode = drive_mode if drive_mode in (DRIVE_MODE_CSP, DRIVE_MODE_CSV) else DRIVE_MODE_CST
        wanted = self.law_mode()
        if wanted == self.law.mode:
            return False
        self.law.set_mode(wanted)
        return True

    def set_load(self, load: PatientLoad) -> None:
        """A new nominal load (other patient or profile): the estimate restarts from it."""
        self.nominal_load = load
        self.identifier.reset(load)
        self._use_load(load)

    def set_adaptation(self, enabled: bool) -> None:
        """Enable/disable the estimate in the feed-forward; disabling goes back to the nominal load."""
        self.adaptation_enabled = enabled
        if not enabled:
            self._use_load(self.nominal_load)

    def _use_load(self, load: PatientLoad) -> None:
        self.model_load = load
        self.law.set_model(self.unloaded.with_load(load))

    def holding_torque(self, crank_angle: float) -> float:
        """N*m, the current model's static torque at ``crank_angle`` (what a holding brake carries)."""
        return self.law.model.inverse_dynamics(crank_angle, 0.0, 0.0).total

    def estimate(self) -> LoadEstimate:
        return self.identifier.estimate()

    def inhibit(self, reason: str) -> CycleResult:
        """Zero torque for ``reason`` (see :meth:`ControlLaw.inhibit`)."""
        self.detector.reset()
        return CycleResult(self.law.inhibit(reason), None)

    def standby(self, crank_angle: float) -> CycleResult:
        """Drive not enabled: the holding torque at ``crank_angle`` (see :meth:`ControlLaw.standby`)."""
        self.detector.reset()
        return CycleResult(self.law.standby(self.holding_torque(crank_angle)), None)

    def step(self, reference: Reference, sample: BoardSample, now: float) -> CycleResult:
        """One cycle on a measured board state (``now`` on the clock of ``sample.stamp``)."""
        state = MeasuredState(sample.stamp, sample.crank_angle, sample.crank_velocity,
                              sample.commanded_torque)
        output = self.law.update(reference, state, now)
        if not output.torque_given:
            self.detector.reset()
            return CycleResult(output, None)
        applied = (sample.measured_torque if self.interaction_source == "measured"
                   else sample.commanded_torque)
        model_torque = self.law.model.inverse_dynamics(sample.crank_angle, sample.crank_velocity,
                                                       sample.crank_acceleration).total
        interaction = self.detector.update(sample.stamp, applied, model_torque)
        self.identifier.update(sample.stamp, sample.crank_angle, sample.crank_velocity,
                               sample.crank_acceleration, applied,
                               allow=not (output.saturated or self.detector.active))
        return CycleResult(output, interaction, self._adapt(sample.stamp))

    def _adapt(self, stamp: float) -> bool:
        if not self.adaptation_enabled:
            return False
        if self._last_adaptation is not None and stamp - self._last_adaptation < self.adaptation_period:
            return False
        self._last_adaptation = stamp
        load = self.identifier.current_load()
        if load is None or self.identifier.rls.updates == 0:
            return False
        self._use_load(PatientLoad(load.mass, load.distance, load.offset, load.inertia))
        return True
