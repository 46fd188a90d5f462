"""The project's controller against Basilisk's own: mrpFeedback + rwMotorTorque flying the same
reference on the Basilisk truth (where the basilisk extra is installed).

Basilisk's side is a flight-software chain in one simulation: simpleNav (no noise) ->
attTrackingError (against the reference written each second) -> mrpFeedback (with the wheels'
gyroscopic term) -> rwMotorTorque (minimum norm, three control axes) -> the wheels' motor
torques, held over each 1 s control period. The project's side is
:func:`testbed.control.flight.fly` with :class:`~testbed.physics.basilisk_plant.BasiliskPlant`,
whose wheels take relative accelerations. The two differ by what they hold over a period: a
motor torque acts on the hub inertia ``J - I_w G G^T``, a relative acceleration on the locked
``J`` (the allocations ``G u_s = -L`` and ``I_w G nu_dot = -L``); that ``I_w / J ~ 3e-5``
relative difference of the torque's effect bounds the difference of the responses.
"""

import dataclasses

import numpy as np
import pytest

pytest.importorskip("Basilisk")

from Basilisk.architecture import messaging  # noqa: E402
from Basilisk.fswAlgorithms import attTrackingError, mrpFeedback, rwMotorTorque  # noqa: E402
from Basilisk.simulation import reactionWheelStateEffector, simpleNav, spacecraft, svIntegrators  # noqa: E402
from Basilisk.utilities import RigidBodyKinematics, SimulationBaseClass, simIncludeRW  # noqa: E402

from testbed.config import REALIZABLE  # noqa: E402
from testbed.control import AttitudeController, HoldReference, MrpFeedback, SlewSequence  # noqa: E402
from testbed.control.attitude import mrp_from_quat, pointing_error, quat_from_rotation_vector  # noqa: E402
from testbed.control.flight import ExactSensors, fly  # noqa: E402
from testbed.geometry import axes_from_theta, quat_to_dcm, theta_from_axes  # noqa: E402
from testbed.physics.basilisk_plant import BasiliskPlant  # noqa: E402

K, P, DT, PHYSICS_DT = 0.5, 10.0, 1.0, 0.01
NANO = 1_000_000_000


def basilisk_flight(cfg, reference, duration):
    """Pointing error [rad] at every control instant of Basilisk's own chain flying ``reference``."""
    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("p")
    proc.addTask(sim.CreateNewTask("dyn", int(PHYSICS_DT * NANO)), 20)
    proc.addTask(sim.CreateNewTask("fsw", int(DT * NANO)), 10)
    sc = spacecraft.Spacecraft()
    sc.hub.mHub = 100.0
    sc.hub.IHubPntBc_B = cfg.J_B_array.tolist()  # the locked inertia, as the testbed's Basilisk plant
    integrator = svIntegrators.svIntegratorRK4(sc)
    sc.setIntegrator(integrator)
    factory = simIncludeRW.rwFactory()
    for i in range(cfg.n_wheels):
        factory.create("custom", cfg.G_B[:, i].tolist(), Js=float(cfg.I_w), RWModel=messaging.BalancedWheels,
                       useRWfriction=False, useMinTorque=False, useMaxTorque=False)
    rw = reactionWheelStateEffector.ReactionWheelStateEffector()
    rw.setMaxWheelAcceleration(float("inf"))
    rw.setLargeTorqueThreshold(float("inf"))
    factory.addToSpacecraft("wheels", rw, sc)
    sim.AddModelToTask("dyn", rw, None, 2)
    sim.AddModelToTask("dyn", sc, None, 1)
    nav = simpleNav.SimpleNav()
    nav.scStateInMsg.subscribeTo(sc.scStateOutMsg)
    sim.AddModelToTask("dyn", nav, None, 0)
    ref_payload = messaging.AttRefMsgPayload()
    ref_msg = messaging.AttRefMsg().write(ref_payload)
    err = attTrackingError.attTrackingError()
    err.attNavInMsg.subscribeTo(nav.attOutMsg)
    err.attRefInMsg.subscribeTo(ref_msg)
    veh = messaging.VehicleConfigMsgPayload()
    veh.ISCPntB_B = cfg.J_B_array.ravel().tolist()
    veh_msg = messaging.VehicleConfigMsg().write(veh)
    rw_config = factory.getConfigMessage()
    ctl = mrpFeedback.mrpFeedback()
    ctl.K, ctl.P, ctl.Ki = K, P, -1.0
    ctl.guidInMsg.subscribeTo(err.attGuidOutMsg)
    ctl.vehConfigInMsg.subscribeTo(veh_msg)
    ctl.rwParamsInMsg.subscribeTo(rw_config)
    ctl.rwSpeedsInMsg.subscribeTo(rw.rwSpeedOutMsg)
    alloc = rwMotorTorque.rwMotorTorque()
    alloc.controlAxes_B = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
    alloc.vehControlInMsg.subscribeTo(ctl.cmdTorqueOutMsg)
    alloc.rwParamsInMsg.subscribeTo(rw_config)
    rw.rwMotorCmdInMsg.subscribeTo(alloc.rwMotorTorqueOutMsg)
    for i, module in enumerate((err, ctl, alloc)):
        sim.AddModelToTask("fsw", module, None, 3 - i)
    sim.InitializeSimulation()
    sigma_state = sc.dynManager.getStateObject(sc.hub.nameOfHubSigma)

    def write_reference(t):
        r = reference(t)
        C_NR = quat_to_dcm(r.q_RN)
        ref_payload.sigma_RN = mrp_from_quat(r.q_RN).tolist()
        ref_payload.omega_RN_N = (C_NR @ r.omega_RN_R).tolist()
        ref_payload.domega_RN_N = (C_NR @ r.omega_dot_RN_R).tolist()
        ref_msg.write(ref_payload, int(round(t * NANO)))

    # A run to stop time t executes the tasks due at t: the software at t must find the reference of t
    # written before the run that reaches t.
    errors = []
    for k in range(int(round(duration / DT)) + 1):
        t = k * DT
        write_reference(t)
        sim.ConfigureStopTime(int(round(t * NANO)))
        sim.ExecuteSimulation()
        q = np.asarray(RigidBodyKinematics.MRP2EP(np.asarray(sigma_state.getState()).ravel()), dtype=float)
        errors.append(pointing_error(q, reference(t).q_RN))
    return np.array(errors)


def project_flight(cfg, reference, duration):
    plant = BasiliskPlant(cfg, PHYSICS_DT)
    ctl = AttitudeController(reference, MrpFeedback(K, P), cfg.J_B_array, cfg.I_w, axes_from_theta)
    return fly(plant, ExactSensors(), ctl, theta_from_axes(plant.G_B), duration, DT, cfg.I_w).pointing_error


@pytest.mark.parametrize("case", ["hold", "slew"])
def test_project_loop_flies_as_basilisk_mrp_feedback(case):
    """Within 1e-5 of the manoeuvre's angle (measured: 1.5e-6 of a 2 deg hold recovery, 2.7e-6 of a
    22 deg slew), and the difference doubles with the wheels' spin inertia: it is the hub-versus-locked
    inertia that a held motor torque and a held relative acceleration act on."""
    if case == "hold":  # recover from a 2 deg offset
        reference, angle = HoldReference(quat_from_rotation_vector(np.radians([1.0, -1.0, 1.0]) * 2 / np.sqrt(3))), 2.0
    else:
        reference, angle = SlewSequence([[0.0, 20.0, 10.0]], 0.01, 5e-4, 10.0, grid=DT), np.hypot(20.0, 10.0)
    differences = []
    for I_w in (1e-3, 2e-3):
        cfg = dataclasses.replace(REALIZABLE, I_w=I_w, I_transverse=I_w)
        ours, theirs = project_flight(cfg, reference, 150.0), basilisk_flight(cfg, reference, 150.0)
        differences.append(np.abs(ours - theirs).max())
    assert differences[0] < 1e-5 * np.radians(angle)
    assert differences[1] / differences[0] == pytest.approx(2.0, rel=0.02)
