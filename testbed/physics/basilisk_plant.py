"""Basilisk truth plant: a rigid hub with balanced reaction wheels in Basilisk's spacecraft dynamics.

An optional second truth engine behind the :class:`testbed.physics.plant.Plant` protocol. It needs
Basilisk (``pip install -e ".[basilisk]"``, which installs ``bsk``); the rest of the testbed
imports this module only on use (:func:`testbed.run.parts.build_plant`).

Model
-----
A ``spacecraft.Spacecraft`` hub integrated with ``svIntegratorRK4`` at ``dt``, and one
``reactionWheelStateEffector`` wheel per column of ``G_B`` with
``RWModel = BalancedWheels``, spin inertia ``Js = I_w``, no friction, no torque or speed
limits. Basilisk's wheel speeds ``Omega`` are relative to the hub, as the paper's ``nu``.

Balanced wheels add no mass properties to the hub (their mass and position never enter
the dynamics), so the hub inertia ``IHubPntBc_B`` is the locked inertia of the whole
spacecraft, the ``J`` of eq. (1), not ``J`` less ``I_w a_i a_i^T``. With that choice,
Basilisk's hub and wheel equations are

    J omega_dot + omega x (J omega + I_w G_B nu) + I_w G_B nu_dot = 0      (eqs. 2-3)
    nu_dot_i = u_s,i / I_w - a_i^T omega_dot                             (wheel i)

Wheel drive
-----------
Basilisk takes motor torques ``u_s`` (``ArrayMotorTorqueMsg`` into ``rwMotorCmdInMsg``),
the paper's plant a relative acceleration ``nu_dot`` (eq. 5). Prescribing ``nu_dot = a``
makes the hub equation explicit in ``omega_dot``; the wheel equation then gives the torque:

    omega_dot = -J^-1 [ omega x (J omega + I_w G_B nu) + I_w G_B a ]
    u_s       = I_w ( G_B^T omega_dot + a )

``u_s`` depends on the state through the gyroscopic term. Basilisk holds a motor torque
constant over each of its integration steps, so the drive evaluates the law at the
step's predicted midpoint state (one Euler half step of ``omega`` and ``nu``), which makes
the step's mean acceleration equal ``a`` to second order in ``dt``, and recomputes it every
physics step. As in :class:`testbed.physics.mujoco_plant.MujocoPlant`, ``a`` adds a deadbeat
correction of the wheel-rate error against the integral of the commands,
``a = u + (nu_ref - nu) / h`` over the update interval ``h``, so the residual does not
accumulate. From a tumble under 8 s of varying commands this stays within 3e-12 rad/s of
the analytic twin in ``nu`` and 2e-15 rad/s in ``omega`` (the tests' bounds; holding the
torque from the start of each step instead misses ``nu`` by 1.5e-10). When the total angular
momentum is zero, ``omega x H_B = 0``, ``omega_dot`` is constant and so is ``u_s``: the
plant then holds one torque over the whole command.

External torque (beyond the paper, :mod:`testbed.physics.environment`): with an orbit, Earth
is Basilisk's central point-mass gravity body, the hub starts on the orbit's ``r_N(0)``,
``v_N(0)`` and Basilisk propagates it, and Basilisk's own ``GravityGradientEffector`` applies
the gravity-gradient torque (with ``IHubPntBc_B`` the locked J it is ``3 mu / r^5 r_B x J r_B``).
The residual torques go through an ``extForceTorque`` effector, set every physics step to the
residual at the step's midpoint (time, and the attitude one half step ahead); the total
momentum then changes, so the plant never holds one torque over a command.

Attitude: Basilisk's MRP ``sigma_BN`` is converted to the testbed's ``q_BN`` (wxyz,
``v_N = C(q_BN) v_B``); the sign is kept continuous across MRP shadow-set switches.
"""

from __future__ import annotations

import numpy as np

from testbed.geometry import triangle_problem
from testbed.geometry import quat_to_dcm
from testbed.physics.environment import Environment
from testbed.physics.plant import PlantInstability, PlantState, initial_state, steps_in
from testbed.config.spacecraft import SpacecraftConfig

try:
    from Basilisk.architecture import messaging
    from Basilisk.simulation import (GravityGradientEffector, extForceTorque, reactionWheelStateEffector, spacecraft,
                                     svIntegrators)
    from Basilisk.utilities import RigidBodyKinematics, SimulationBaseClass, simIncludeGravBody, simIncludeRW
except ImportError as exc:  # an optional engine: say how to get it
    raise ImportError("plant 'basilisk' needs Basilisk, an optional dependency: "
                      'pip install -e ".[basilisk]" in the project root') from exc

ZERO_MOMENTUM = 1e-12  # |H| [N m s] below which one held torque is exact over a command
NANO = 1_000_000_000  # Basilisk's clock counts integer nanoseconds
_TASK, _PROCESS = "dynamics", "plant"


def basilisk_problem(cfg: SpacecraftConfig) -> str | None:
    """Why Basilisk cannot simulate ``cfg`` faithfully, or None.

    Basilisk refuses a hub inertia that violates the triangle inequality, and this plant
    models neither wheel friction nor torque or speed limits nor unequal wheels.
    """
    why = triangle_problem(cfg.J_B_array)
    if why is not None:
        return (f"J_B of '{cfg.name}': {why}; Basilisk refuses such a hub inertia "
                "('not a valid inertia tensor'); use the 'realizable' spacecraft preset or another "
                "physical J_B")
    if cfg.wheel_coulomb_friction != 0.0 or cfg.wheel_viscous_friction != 0.0:
        return (f"wheel friction (wheel_coulomb_friction = {cfg.wheel_coulomb_friction}, "
                f"wheel_viscous_friction = {cfg.wheel_viscous_friction}) must be 0: "
                "the Basilisk plant does not model it")
    if np.isfinite(cfg.max_wheel_torque) or np.isfinite(cfg.max_wheel_speed):
        return (f"max_wheel_torque = {cfg.max_wheel_torque} and max_wheel_speed = "
                f"{cfg.max_wheel_speed} must both be inf: the Basilisk plant does not model wheel limits")
    if np.ndim(cfg.I_w) != 0 or np.ndim(cfg.wheel_mass) != 0:
        return (f"I_w = {cfg.I_w!r} and wheel_mass = {cfg.wheel_mass!r} must be one number for every wheel: "
                "the Basilisk plant models identical wheels")
    return None


def hub_inertia_B(cfg: SpacecraftConfig) -> np.ndarray:
    """Basilisk's ``IHubPntBc_B`` (3, 3) [kg m^2] for ``cfg``: the locked inertia ``J_B`` itself.

    Balanced wheels add no mass properties to the hub, and their spin inertia enters only
    as ``Js Omega`` in the momentum, ``H_B = IHubPntBc_B omega + I_w G_B nu``: with the
    locked inertia that is eq. (1). Subtracting ``I_w a_i a_i^T`` would leave the locked
    inertia short by that much (checked from rest: ``J omega = -I_w G_B nu`` holds to
    round-off with ``J_B``, and misses by about ``I_w / J`` relative without it).
    """
    return cfg.J_B_array


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors (cheaper than numpy.cross: docs/performance.md)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


class BasiliskPlant:
    """Basilisk hub plus balanced reaction wheels, driven by wheel-acceleration commands.

    Parameters
    ----------
    cfg : SpacecraftConfig
        Must satisfy the triangle inequality and have no friction and no wheel limits
        (see :func:`basilisk_problem`); ``wheel_mass``, ``wheel_positions_B`` and
        ``I_transverse`` do not enter (balanced wheels; ``J_B`` already holds them).
    dt : float [s]
        Physics step (Basilisk task rate, RK4); a whole number of nanoseconds.
    environment : Environment or None
        The external torque of an orbit (None: the vacuum); its gravity gradient is Basilisk's own.
    """

    engine = "basilisk"

    def __init__(self, cfg: SpacecraftConfig, dt: float = 0.01, environment: Environment | None = None):
        why = basilisk_problem(cfg)
        if why is not None:
            raise ValueError(why)
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not np.isfinite(dt) or dt <= 0:
            raise ValueError(f"dt must be a positive finite number of seconds, got {dt!r}")
        self._dt_ns = int(round(dt * NANO))
        if self._dt_ns < 1 or abs(self._dt_ns - dt * NANO) > 1e-6:
            raise ValueError(f"dt = {dt} s must be a whole number of nanoseconds (Basilisk's clock)")
        self.cfg = cfg
        self.dt = dt
        self.environment = environment
        self._J = cfg.J_B_array
        self._J_inv = np.linalg.inv(self._J)
        self._I_w = cfg.I_w
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, omega_BN_B=None, nu=None, q_BN=None) -> PlantState:
        """Build a fresh Basilisk simulation at t = 0 in the given state."""
        omega, nu, q = initial_state(self.cfg, omega_BN_B, nu, q_BN)
        cfg = self.cfg
        sim = SimulationBaseClass.SimBaseClass()
        sim.CreateNewProcess(_PROCESS).addTask(sim.CreateNewTask(_TASK, self._dt_ns))
        sc = spacecraft.Spacecraft()
        sc.ModelTag = "bus"
        sc.hub.mHub = cfg.bus_mass + cfg.n_wheels * cfg.wheel_mass  # translation only
        sc.hub.r_BcB_B = [[0.0], [0.0], [0.0]]
        sc.hub.IHubPntBc_B = hub_inertia_B(cfg).tolist()
        sc.hub.omega_BN_BInit = omega.reshape(3, 1).tolist()
        sc.hub.sigma_BNInit = np.asarray(RigidBodyKinematics.EP2MRP(q)).reshape(3, 1).tolist()
        integrator = svIntegrators.svIntegratorRK4(sc)
        sc.setIntegrator(integrator)
        factory = simIncludeRW.rwFactory()
        for i in range(cfg.n_wheels):
            wheel = factory.create("custom", cfg.G_B[:, i].tolist(), Js=float(cfg.I_w),
                                   RWModel=messaging.BalancedWheels, useRWfriction=False,
                                   useMinTorque=False, useMaxTorque=False)
            wheel.Omega = float(nu[i])  # rad/s; the factory's Omega keyword is in RPM
        rw = reactionWheelStateEffector.ReactionWheelStateEffector()
        # Basilisk guards unlimited torques by clamping |nu_dot| at 1e6 rad/s^2 and warning
        # above 10 N m; the modelled wheels have no limits (basilisk_problem), so neither applies.
        rw.setMaxWheelAcceleration(float("inf"))
        rw.setLargeTorqueThreshold(float("inf"))
        factory.addToSpacecraft("wheels", rw, sc)
        # The wheels read the torque command before the hub integrates, so the torque in
        # the message at call time t drives the step [t - dt, t].
        sim.AddModelToTask(_TASK, rw, None, 2)
        sim.AddModelToTask(_TASK, sc, None, 1)
        self._effectors = self._add_environment(sim, sc)
        self._cmd = messaging.ArrayMotorTorqueMsgPayload()
        self._cmd.motorTorque = [0.0] * cfg.n_wheels
        self._cmd_msg = messaging.ArrayMotorTorqueMsg().write(self._cmd)
        rw.rwMotorCmdInMsg.subscribeTo(self._cmd_msg)
        sim.InitializeSimulation()
        sc.computeEnergyMomentum(0.0)  # otherwise H is first computed after the first step
        # Keep the Python handles alive: Basilisk holds raw pointers to them.
        self._sim, self._sc, self._rw, self._factory, self._integrator = sim, sc, rw, factory, integrator
        #: True spin axes (3, n) as Basilisk holds them (it normalises gsHat_B).
        self.G_B = np.column_stack([np.asarray(w.gsHat_B, dtype=float).ravel() for w in factory.rwList.values()])
        self._omega_state = sc.dynManager.getStateObject(sc.hub.nameOfHubOmega)
        self._sigma_state = sc.dynManager.getStateObject(sc.hub.nameOfHubSigma)
        self._nu_state = sc.dynManager.getStateObject(rw.nameOfReactionWheelOmegasState)
        self._q_prev = q
        self._nu_ref = nu.copy()
        self._tau_B = np.zeros(3)  # the external torque the drive's law expects over the next step [N m]
        self._hold = self.environment is None and np.linalg.norm(self._H_N()) <= ZERO_MOMENTUM
        #: Largest |achieved - commanded| mean wheel acceleration over one command [rad/s^2].
        self.drive_error_max_ = 0.0
        #: The same for the last command [rad/s^2].
        self.last_drive_error_ = 0.0
        #: Commands in which a limit clipped the drive (always 0: no limits are modelled).
        self.clipped_commands_ = 0
        return self.state

    def _add_environment(self, sim, sc) -> tuple:
        """Earth's gravity, the gravity-gradient effector and the residual-torque effector (module
        docstring); the Python handles, which must stay alive."""
        env = self.environment
        if env is None:
            return ()
        self._ext = extForceTorque.ExtForceTorque()
        self._ext.ModelTag = "residual_torque"
        sc.addDynamicEffector(self._ext)
        sim.AddModelToTask(_TASK, self._ext, None, 3)
        if env.orbit is None:
            return (self._ext,)
        gravity = simIncludeGravBody.gravBodyFactory()
        earth = gravity.createEarth()
        earth.isCentralBody = True
        earth.mu = env.orbit.mu
        gravity.addBodiesTo(sc)
        sc.hub.r_CN_NInit = env.orbit.position_N(0.0).reshape(3, 1).tolist()
        sc.hub.v_CN_NInit = env.orbit.velocity_N(0.0).reshape(3, 1).tolist()
        gg = GravityGradientEffector.GravityGradientEffector()
        gg.ModelTag = "gravity_gradient"
        gg.addPlanetName(earth.planetName)
        sc.addDynamicEffector(gg)
        sim.AddModelToTask(_TASK, gg, None, 3)
        return self._ext, gravity, earth, gg

    def _set_residual(self) -> None:
        """The residual torque of the next physics step, at its midpoint, into the effector."""
        t = self._sim.TotalSim.CurrentNanos / NANO + 0.5 * self.dt
        w = 0.5 * self.dt * self._omega()
        # The attitude half a step ahead, to first order: C (I + [w x]).
        C_mid = quat_to_dcm(self._q()) @ np.array([[1.0, -w[2], w[1]], [w[2], 1.0, -w[0]], [-w[1], w[0], 1.0]])
        gravity_gradient_B, tau_B = self.environment.parts_B(t, C_mid)
        self._ext.extTorquePntB_B = tau_B.reshape(3, 1).tolist()
        self._tau_B = tau_B + gravity_gradient_B  # what the drive's law balances

    def _omega(self) -> np.ndarray:
        return np.asarray(self._omega_state.getState(), dtype=float).ravel()

    def _nu(self) -> np.ndarray:
        return np.asarray(self._nu_state.getState(), dtype=float).ravel()

    def _q(self) -> np.ndarray:
        q = np.asarray(RigidBodyKinematics.MRP2EP(np.asarray(self._sigma_state.getState()).ravel()), dtype=float)
        return -q if q @ self._q_prev < 0 else q  # same hemisphere as before an MRP switch

    def _H_N(self) -> np.ndarray:
        return np.asarray(self._sc.totRotAngMomPntC_N, dtype=float).ravel()

    @property
    def state(self) -> PlantState:
        q = self._q()
        self._q_prev = q
        return PlantState(self._sim.TotalSim.CurrentNanos / NANO, self._omega(), self._nu(), q, self._H_N())

    # ------------------------------------------------------------------ drive
    def _omega_dot(self, omega: np.ndarray, nu: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Hub angular acceleration (3,) [rad/s^2] for relative wheel accelerations ``a`` (eqs. 2-3),
        under the external torque of the step (``self._tau_B``)."""
        H_B = self._J @ omega + self._I_w * (self.G_B @ nu)
        return -self._J_inv @ (_cross(omega, H_B) + self._I_w * (self.G_B @ a) - self._tau_B)

    def motor_torque(self, omega_BN_B: np.ndarray, nu: np.ndarray, nu_dot: np.ndarray, h: float = 0.0) -> np.ndarray:
        """Motor torques (n,) [N m] that give the relative wheel acceleration ``nu_dot``.

        Parameters
        ----------
        omega_BN_B : (3,) [rad/s]
        nu : (n,) [rad/s] wheel rates relative to the bus
        nu_dot : (n,) [rad/s^2] wanted relative wheel acceleration
        h : float [s]
            Time the torque is held: the law is evaluated at the state predicted for
            ``h / 2`` (one Euler step), so the mean acceleration over ``h`` is ``nu_dot`` to
            second order in ``h``; 0 gives the instantaneous torque.

        Returns
        -------
        u_s : (n,) [N m], ``I_w (G_B^T omega_dot + nu_dot)`` with ``omega_dot`` from eqs. (2)-(3).
        """
        omega_dot = self._omega_dot(omega_BN_B, nu, nu_dot)
        if h > 0.0:
            omega_dot = self._omega_dot(omega_BN_B + 0.5 * h * omega_dot, nu + 0.5 * h * nu_dot, nu_dot)
        return self._I_w * (self.G_B.T @ omega_dot + nu_dot)

    def _run(self, torque: np.ndarray, nsteps: int) -> None:
        """Hold ``torque`` [N m] over the next ``nsteps`` physics steps."""
        self._cmd.motorTorque = torque.tolist()
        self._cmd_msg.write(self._cmd)
        stop_ns = self._sim.TotalSim.CurrentNanos + nsteps * self._dt_ns
        self._sim.ConfigureStopTime(stop_ns)
        # What ExecuteSimulation does when no events are defined, without its per-call
        # Python bookkeeping (about as costly as the step itself: docs/performance.md).
        self._sim.TotalSim.StepUntilStop(stop_ns, -1)

    def step(self, nu_dot_cmd, duration: float) -> PlantState:
        u = np.asarray(nu_dot_cmd, dtype=float)
        if u.shape != (self.cfg.n_wheels,) or not np.all(np.isfinite(u)):
            raise ValueError(f"wheel command must be {self.cfg.n_wheels} finite numbers, got {u}")
        nsteps = steps_in(duration, self.dt)
        nu_start = self._nu()
        if self._hold:
            a = u + (self._nu_ref - nu_start) / duration
            self._run(self.motor_torque(self._omega(), nu_start, a), nsteps)
        else:
            nu_ref = self._nu_ref.copy()
            for _ in range(nsteps):
                if self.environment is not None:
                    self._set_residual()
                a = u + (nu_ref - self._nu()) / self.dt
                self._run(self.motor_torque(self._omega(), self._nu(), a, self.dt), 1)
                nu_ref += u * self.dt
        nu_end = self._nu()
        if not (np.all(np.isfinite(nu_end)) and np.all(np.isfinite(self._omega()))):
            raise PlantInstability(f"Basilisk state not finite at t = {self._sim.TotalSim.CurrentNanos / NANO:.3f} s")
        self._nu_ref = self._nu_ref + u * duration
        self.last_drive_error_ = float(np.abs((nu_end - nu_start) / duration - u).max())
        self.drive_error_max_ = max(self.drive_error_max_, self.last_drive_error_)
        return self.state
