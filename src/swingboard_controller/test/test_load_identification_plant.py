"""Load identification in closed loop on the simulated linkage (swingboard_dynamics.Plant, RK4 1 ms).

The plant carries a known patient load different from the configured one; the controller
(ModelBasedController, the node's logic) tracks a head-like swing and identifies the load from
the measured state and the applied torque.
"""
import math

import pytest
from swingboard_dynamics import Linkage, LinkageDynamics, PatientLoad, Plant, default_config

from swingboard_controller.control_law import ControlSettings, PidGains, Reference
from swingboard_controller.interaction import InteractionSettings
from swingboard_controller.load_identification import IdentificationSettings, LoadIdentifier
from swingboard_controller.model_based_controller import BoardSample, ModelBasedController

DT = 0.001
CONFIG = default_config()
LINKAGE = Linkage(CONFIG)
DYNAMICS = LinkageDynamics(CONFIG, linkage=LINKAGE)
NOMINAL = CONFIG.load
GAINS = PidGains(68.0, 128.0, 7.2)
SETTINGS = ControlSettings(torque_limit=DYNAMICS.crank_torque_limit, torque_rate_limit=2000.0,
                           integral_limit=10.0, transition_time=0.05)


def scaled_load(scale):
    return PatientLoad(NOMINAL.mass * scale, NOMINAL.distance, NOMINAL.offset, NOMINAL.inertia * scale)


def board_motion(t, amplitude=math.radians(18.0), period=6.0):
    w = 2.0 * math.pi / period
    return amplitude * math.sin(w * t), amplitude * w * math.cos(w * t), -amplitude * w * w * math.sin(w * t)


def run(controller, plant, start, seconds, motion=board_motion, external=lambda t: 0.0):
    """Closed loop from time ``start`` for ``seconds``; returns the board angle errors (rad)."""
    applied = plant.dynamics.gravity_torque(plant.crank_angle) if start == 0.0 else run.applied
    errors = []
    for k in range(int(round(seconds / DT))):
        t = start + k * DT
        b, bd, bdd = motion(t)
        q, qd, qdd = LINKAGE.crank_motion_for_board_motion(b, bd, bdd, "forward")
        sample = BoardSample(t, plant.crank_angle, plant.crank_velocity, plant.crank_acceleration,
                             applied, applied)
        result = controller.step(Reference(q, qd, qdd), sample, t)
        errors.append(LINKAGE.board_angle(plant.crank_angle) - b)
        plant.step(applied, DT, external(t))
        applied = result.output.torque
    run.applied = applied
    return errors


def make(true_scale, adapt, interaction=None):
    controller = ModelBasedController(DYNAMICS, NOMINAL, GAINS, SETTINGS, "ff_pid",
                                      identification=IdentificationSettings(),
                                      interaction=interaction or InteractionSettings(threshold=3.0),
                                      adaptation_enabled=adapt, interaction_source="commanded")
    q0 = LINKAGE.crank_angle_for_board_angle(0.0, "forward")
    return controller, Plant(DYNAMICS.with_load(scaled_load(true_scale)), q0, 0.0)


@pytest.mark.parametrize("true_scale", [0.7, 1.3])
def test_estimate_converges_to_the_true_load(true_scale):
    controller, plant = make(true_scale, adapt=False)
    run(controller, plant, 0.0, 20.0)
    estimate = controller.estimate()
    true_theta = LoadIdentifier.parameters_of(scaled_load(true_scale))
    assert estimate.excited and estimate.updates > 500
    # The gravity moment m*d is what the motion excites: within 2 %.
    assert estimate.theta[1] == pytest.approx(true_theta[1], rel=0.02)
    # Mass from it with the configured geometry: within 10 %, and the error inside 3 stated sigmas.
    assert estimate.load.mass == pytest.approx(true_scale * NOMINAL.mass, rel=0.1)
    assert abs(estimate.load.mass - true_scale * NOMINAL.mass) < 3.0 * estimate.mass_stddev
    assert estimate.residual_rms < 0.2


def test_adaptation_removes_the_tracking_error_of_a_wrong_load():
    errors = {}
    for adapt in (False, True):
        controller, plant = make(1.3, adapt)
        trace = run(controller, plant, 0.0, 24.0)[12000:]        # the second half
        errors[adapt] = math.sqrt(sum(e * e for e in trace) / len(trace))
    assert errors[True] < 0.5 * errors[False], errors
    assert controller.model_load.mass == pytest.approx(1.3 * NOMINAL.mass, rel=0.1)


def test_board_at_rest_is_not_excited_and_freezes_the_estimate():
    controller, plant = make(1.3, adapt=False)
    run(controller, plant, 0.0, 12.0)
    before = controller.estimate()
    resting = lambda t: (0.0, 0.0, 0.0)     # noqa: E731 - hold the board at neutral
    run(controller, plant, 12.0, 15.0, motion=resting)
    after = controller.estimate()
    assert not after.excited
    frozen = controller.identifier.rls.updates
    run(controller, plant, 27.0, 3.0, motion=resting)
    assert controller.identifier.rls.updates == frozen
    assert after.theta[1] == pytest.approx(before.theta[1], rel=0.02)


def test_patient_resistance_is_not_learned_as_load():
    controller, plant = make(1.0, adapt=False,
                             interaction=InteractionSettings(threshold=2.0, hold_time=0.3, cooldown=60.0))
    run(controller, plant, 0.0, 12.0)
    before = controller.estimate().theta
    # 4 s of the patient pushing against the board with 5 N*m at the crank.
    run(controller, plant, 12.0, 4.0, external=lambda t: -5.0)
    after = controller.estimate().theta
    assert after[1] == pytest.approx(before[1], rel=0.03)
