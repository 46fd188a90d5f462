"""Another simulator's log: a Basilisk scenario of its own, written in the telemetry schema and
identified with ``testbed identify`` (docs/telemetry.md).

The spacecraft is not the testbed's: a hub of J_B below (off-diagonal products of inertia
included) with four reaction wheels of Basilisk's ``reactionWheelStateEffector``, their
spin axes ``gsHat_B`` a 30-degree pyramid each turned off its nominal direction by about
2 degrees (a seeded misalignment the identification must find). The flight software
commands motor torques (sinusoids of four periods, so that every wheel-space direction is
excited); the sensors are this script's own: gyro, tachometer and attitude noise and lost
samples from its own seeded generator, sampled at 1 Hz. The log has no commanded relative
accelerations (the flight software sent torques), so the rate estimators do not apply;
``rls`` identifies it, with the exact wheel term of R (``R_wheel_model = "axes"``).

    python examples/basilisk_telemetry.py                      # writes and identifies
    python examples/basilisk_telemetry.py --out logs --duration 3000

Without Basilisk (``pip install -e ".[basilisk]"``) it says so and exits 0. The shipped
``examples/telemetry/basilisk_pyramid.parquet`` is this script's output at its defaults;
its identification is checked in ``tests/examples/test_basilisk_telemetry.py``.
"""

from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path

import numpy as np

J_B = np.array([[32.0, 0.6, -0.4], [0.6, 36.0, 0.3], [-0.4, 0.3, 41.0]])  # [kg m^2], physical
I_W = 0.02  # wheel spin inertia Js [kg m^2]
ELEVATION_DEG, MISALIGNMENT_DEG = 30.0, 2.0
TORQUE_PERIODS_S = (97.0, 131.0, 173.0, 223.0)
PEAK_ACCEL = 1.5  # commanded torque / Js [rad/s^2]
SIGMA_GYRO, SIGMA_WHEEL, SIGMA_ATTITUDE = 2e-5, 0.05, 1e-4  # [rad/s], [rad/s], [rad]
LOST_PROBABILITY = 0.01
PHYSICS_DT_NS = 10_000_000  # RK4 at 0.01 s
NANO = 1_000_000_000


def pyramid_axes() -> np.ndarray:
    """The nominal axes (4, 3): elevation 30 degrees, azimuths 45 + 90 i degrees."""
    e = np.radians(ELEVATION_DEG)
    az = np.radians(45.0 + 90.0 * np.arange(4))
    return np.column_stack([np.cos(e) * np.cos(az), np.cos(e) * np.sin(az), np.full(4, np.sin(e))])


def misaligned(axes: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Each axis turned by MISALIGNMENT_DEG about a random direction normal to it."""
    out = []
    for a in axes:
        v = np.cross(a, rng.normal(size=3))
        v /= np.linalg.norm(v)
        angle = np.radians(MISALIGNMENT_DEG) * (0.5 + rng.random())
        out.append(np.cos(angle) * a + np.sin(angle) * v)
    return np.array(out)


def simulate(duration_s: int, seed: int):
    """The Basilisk run: per second, the true rates, MRP attitude and wheel speeds, and the torques."""
    from Basilisk.architecture import messaging
    from Basilisk.simulation import reactionWheelStateEffector, spacecraft, svIntegrators
    from Basilisk.utilities import RigidBodyKinematics, SimulationBaseClass, simIncludeRW

    rng = np.random.default_rng(seed)
    axes_true = misaligned(pyramid_axes(), rng)
    sim = SimulationBaseClass.SimBaseClass()
    sim.CreateNewProcess("process").addTask(sim.CreateNewTask("dynamics", PHYSICS_DT_NS))
    sc = spacecraft.Spacecraft()
    sc.hub.mHub, sc.hub.r_BcB_B = 300.0, [[0.0], [0.0], [0.0]]
    sc.hub.IHubPntBc_B = J_B.tolist()  # balanced wheels add no inertia: this is the locked J
    sc.hub.omega_BN_BInit, sc.hub.sigma_BNInit = [[0.0], [0.0], [0.0]], [[0.0], [0.0], [0.0]]
    integrator = svIntegrators.svIntegratorRK4(sc)
    sc.setIntegrator(integrator)
    factory = simIncludeRW.rwFactory()
    for a in axes_true:
        factory.create("custom", a.tolist(), Js=I_W, RWModel=messaging.BalancedWheels, useRWfriction=False,
                       useMinTorque=False, useMaxTorque=False).Omega = 0.0
    rw = reactionWheelStateEffector.ReactionWheelStateEffector()
    factory.addToSpacecraft("wheels", rw, sc)
    sim.AddModelToTask("dynamics", rw, None, 2)
    sim.AddModelToTask("dynamics", sc, None, 1)
    cmd = messaging.ArrayMotorTorqueMsgPayload()
    cmd.motorTorque = [0.0] * 4
    msg = messaging.ArrayMotorTorqueMsg().write(cmd)
    rw.rwMotorCmdInMsg.subscribeTo(msg)
    sim.InitializeSimulation()
    omega_state = sc.dynManager.getStateObject(sc.hub.nameOfHubOmega)
    sigma_state = sc.dynManager.getStateObject(sc.hub.nameOfHubSigma)
    nu_state = sc.dynManager.getStateObject(rw.nameOfReactionWheelOmegasState)
    phases = rng.uniform(0, 2 * np.pi, 4)
    omega, nu, q = [], [], []
    for k in range(duration_s + 1):
        omega.append(np.asarray(omega_state.getState(), dtype=float).ravel())
        nu.append(np.asarray(nu_state.getState(), dtype=float).ravel())
        q_k = np.asarray(RigidBodyKinematics.MRP2EP(np.asarray(sigma_state.getState()).ravel()), dtype=float)
        q.append(-q_k if q and q_k @ q[-1] < 0 else q_k)
        if k == duration_s:
            break
        cmd.motorTorque = (I_W * PEAK_ACCEL * np.sin(2 * np.pi * k / np.array(TORQUE_PERIODS_S) + phases)).tolist()
        msg.write(cmd)
        sim.ConfigureStopTime((k + 1) * NANO)
        sim.ExecuteSimulation()
    G_B = np.column_stack([np.asarray(w.gsHat_B, dtype=float).ravel() for w in factory.rwList.values()])
    return np.array(omega), np.array(nu), np.array(q), G_B, rng


def sensed(omega, nu, q, rng):
    """This script's sensors: Gaussian noise on rates and attitude, lost samples as NaN."""
    from testbed.geometry import quat_mul

    k = len(omega)
    omega_meas = omega + SIGMA_GYRO * rng.normal(size=omega.shape)
    nu_meas = nu + SIGMA_WHEEL * rng.normal(size=nu.shape)
    half = 0.5 * SIGMA_ATTITUDE * rng.normal(size=(k, 3))  # small rotations: q = (1, dphi / 2) normalised
    dq = np.column_stack([np.ones(k), half])
    dq /= np.linalg.norm(dq, axis=1, keepdims=True)
    q_meas = np.array([quat_mul(a, b) for a, b in zip(q, dq)])
    lost = (rng.random(k) < LOST_PROBABILITY).astype(float)
    lost[0] = 0.0
    for x in (omega_meas, nu_meas, q_meas):
        x[lost == 1] = np.nan
    return omega_meas, nu_meas, q_meas, lost


def write(out: Path, duration_s: int, seed: int) -> tuple[Path, Path]:
    """Simulate, sense and write ``basilisk_pyramid.parquet`` and its truth into ``out``."""
    from testbed.outputs import AtomicFiles
    from testbed.telemetry import EstimatorSettings, Layout, Rows, TelemetryHeader, Truth, write_log

    omega, nu, q, G_B, rng = simulate(duration_s, seed)
    omega_meas, nu_meas, q_meas, lost = sensed(omega, nu, q, rng)
    header = TelemetryHeader(
        n_wheels=4, J_B=J_B, I_w=np.full(4, I_W), theta0=pyramid_axes().ravel(), P0=0.01 * np.eye(12),
        sigma_gyro=np.full(3, SIGMA_GYRO), sigma_wheel=SIGMA_WHEEL, sigma_attitude=SIGMA_ATTITUDE, H_N=np.zeros(3),
        estimator=EstimatorSettings(kind="rls", R_wheel_model="axes"),
        source=f"examples/basilisk_telemetry.py --duration {duration_s} --seed {seed} (Basilisk, RK4 0.01 s)")
    rows = Rows(first=0, t=np.arange(duration_s + 1, dtype=float), omega_BN_B=omega_meas, nu=nu_meas, q_BN=q_meas,
                nu_dot_cmd=None, lost=lost)
    buffer = io.BytesIO()
    write_log(buffer, "parquet", header, Layout(has_attitude=True, has_commands=False, has_lost=True), [rows])
    log, truth = out / "basilisk_pyramid.parquet", out / "basilisk_pyramid.truth.toml"
    out.mkdir(parents=True, exist_ok=True)
    with AtomicFiles(replace=True) as files:  # regenerates the shipped files on purpose
        files.stage(log, buffer.getvalue())
        files.stage(truth, Truth(G_B.T.ravel(), np.zeros(3)).to_text(source=header.source).encode())
        files.commit()
    return log, truth


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/basilisk", help="folder for the log and its truth")
    parser.add_argument("--duration", type=int, default=600, help="seconds to simulate (default 600)")
    parser.add_argument("--seed", type=int, default=7, help="misalignment and noise seed (default 7)")
    args = parser.parse_args(argv)
    try:
        import Basilisk  # noqa: F401
    except ImportError:
        print('Basilisk is not installed (pip install -e ".[basilisk]"): nothing to do', file=sys.stderr)
        return 0
    log, truth = write(Path(args.out), args.duration, args.seed)
    print(f"wrote {log} and {truth}", file=sys.stderr)
    from testbed.cli import main as testbed

    return testbed(["identify", str(log), "--truth", str(truth), "--force", "--quiet"])


if __name__ == "__main__":
    sys.exit(main())
