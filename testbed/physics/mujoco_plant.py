"""MuJoCo truth plant: the bus moves only through the physics of the driven hinges.

Wheel drive
-----------
A command is a relative wheel acceleration ``u = nu_dot`` (eq. 5). The drive is a
computed-torque controller on MuJoCo's own dynamics: after ``mj_forward`` the hinge
accelerations under the present torques ``tau`` are ``qacc_w``, and they are affine in
``tau`` with the gain ``(E_w^T M^-1 E_w)`` (the wheel block of the inverse mass matrix,
constant for axisymmetric wheels). So

    tau_new = tau + W (a_des - qacc_w),   W = (E_w^T M^-1 E_w)^-1

makes the instantaneous hinge acceleration exactly ``a_des``. To stop round-off and the
within-step variation of the gyroscopic torque from accumulating, ``a_des`` adds a deadbeat
correction of the wheel-rate error against the integral of the commands:
``a_des = u + (nu_ref - nu) / h`` over the update interval ``h``.

When the total angular momentum is zero, ``omega x H_B = 0`` and the torque that gives a
constant ``u`` is itself constant, so the plant holds it over the whole command with
``mj_step(..., nstep)``. Otherwise the torque changes with the state through the gyroscopic
coupling, and holding it within a physics step would make the drive, and so the whole
simulation, second order in ``dt``. So the plant evaluates the law at every RK4 stage: a
MuJoCo control callback (``mjcb_control``, installed only while this plant steps) computes,
from the stage's state and MuJoCo's own factorised mass matrix, the hinge accelerations
without motor torque, ``x_w = E_w M^-1 (qfrc_passive - qfrc_bias)`` (viscous damping
included), and sets ``tau = W (a_des - x_w)``, within the limits. RK4 then integrates the
closed loop ``nu_dot = a_des(state)``, fourth order, and ``nu_dot = u`` holds at every stage,
so the wheel rates are integrated exactly up to round-off. With dry hinge friction
(``frictionloss``, a constraint MuJoCo solves after the controls) the torque is instead
recomputed once per physics step from the accelerations under the present torques.

The per-stage callbacks run in C where the kernel is built (:mod:`testbed.physics.stage_kernel`,
a C function pointer MuJoCo calls with no Python in between), for a drive without limits: one
``mjcb_control`` that adds the environment's torque (below) to ``qfrc_passive`` and then sets
the drive's torque. MuJoCo computes ``qfrc_passive`` before the control callback and reads it
only after, so that is what the passive-force callback adds, and the kernel's arithmetic is the
Python callbacks', operation for operation: the two give the same bits.

External torque (beyond the paper, :mod:`testbed.physics.environment`): MuJoCo's gravity is
uniform and produces no gravity-gradient torque, so the environment's torque in B is added to
the free joint's rotational dofs (body-frame torques) in MuJoCo's passive-force callback
(``mjcb_passive``, installed only while this plant steps, like the control callback). MuJoCo
calls it at every RK4 stage with the stage's time and attitude, so the torque is integrated to
fourth order; it lands in ``qfrc_passive``, which the drive's law reads, so the drive still
delivers the commanded wheel accelerations under it. With an environment the total momentum
changes, so the plant never holds one torque over a command.

Limits (beyond the paper, off in its presets): the drive compensates hinge friction
(MuJoCo ``frictionloss``/``damping``: it is inside ``qacc_w``) as a real wheel controller
would, lowers ``a_des`` so no wheel ends an update beyond ``max_wheel_speed``, and clips the
torque to ``max_wheel_torque``. A clipped command is counted, its achieved acceleration
differs from the commanded one (``last_drive_error_``), and the rate reference is reset to
the achieved rate (anti-windup) so the drive does not chase the lost motion afterwards.
"""

from __future__ import annotations

import mujoco
import numpy as np

from testbed.config.mjcf import build_model, spin_axes, wheel_layout
from testbed.config.spacecraft import SpacecraftConfig
from testbed.physics.environment import Environment
from testbed.physics.plant import PlantInstability, PlantState, initial_state, steps_in
from testbed.physics.stage_kernel import MAX_WHEELS, StageBinding, kernel
from testbed.signals import raise_if_interrupted

ZERO_MOMENTUM = 1e-12  # |H| [N m s] below which the hold-torque path is exact
MAX_STEPS_PER_CALL = 2000  # physics steps per mj_step call: a signal is seen between calls (well under 1 s)
WARNINGS = {"mjWARN_BADQACC": "an acceleration", "mjWARN_BADQVEL": "a velocity", "mjWARN_BADQPOS": "a position",
            "mjWARN_BADCTRL": "a motor command"}  # ... became NaN, infinite or huge


def _step(m: mujoco.MjModel, d: mujoco.MjData, nsteps: int) -> None:
    """``mj_step(m, d, nstep=nsteps)`` in calls of at most :data:`MAX_STEPS_PER_CALL` steps (the
    same steps, the same bits): a long command at a small step would otherwise hold off
    SIGINT and SIGTERM for as long as it runs; a held one is honoured between the calls."""
    while nsteps > 0:
        k = min(nsteps, MAX_STEPS_PER_CALL)
        mujoco.mj_step(m, d, nstep=k)
        nsteps -= k
        if nsteps:
            raise_if_interrupted()


class MujocoPlant:
    """Free bus plus hinge wheels in MuJoCo, driven by wheel-acceleration commands.

    The model is built from ``cfg``, or compiled from ``cfg.mjcf`` (a user's MJCF, with its own
    time step and integrator unless ``dt`` or ``integrator`` is given). The bus is the body with
    the free joint, the wheels its hinges, each driven by its motor (torque = gear x gain x ctrl);
    see :mod:`testbed.config.mjcf.read`. ``environment`` adds the external torque of an orbit
    (None: the vacuum).
    """

    engine = "mujoco"

    def __init__(self, cfg: SpacecraftConfig, dt: float | None = None, integrator: str | None = None,
                 environment: Environment | None = None):
        self.cfg = cfg
        self.environment = environment
        self.model = build_model(cfg, dt, integrator)
        self.dt = float(self.model.opt.timestep)
        self.data = mujoco.MjData(self.model)
        m = self.model
        lay = wheel_layout(m)
        self._bus = lay.bus
        q, v = m.jnt_qposadr[lay.free], m.jnt_dofadr[lay.free]
        self._q_BN, self._omega = slice(q + 3, q + 7), slice(v + 3, v + 6)
        self._dofs = m.jnt_dofadr[list(lay.hinges)]
        # The wheel dofs as a slice (views, no copies) where they are consecutive, as in a built model.
        consecutive = np.array_equal(self._dofs, np.arange(self._dofs[0], self._dofs[0] + len(self._dofs)))
        self._w = slice(int(self._dofs[0]), int(self._dofs[-1]) + 1) if consecutive else self._dofs
        self._act = np.array(lay.actuators)
        self._torque_per_ctrl = lay.torque_per_ctrl
        self._passive = bool(np.any(m.dof_damping) or np.any(m.dof_frictionloss))
        self._limited = bool(np.isfinite(cfg.max_wheel_torque) or np.isfinite(cfg.max_wheel_speed))
        # The per-stage drive needs the hinge accelerations affine in the torques before the
        # constraint stage: dry friction (frictionloss) is a constraint, damping is not.
        self._per_stage = not np.any(m.dof_frictionloss)
        self._f = np.zeros((1, m.nv))  # qfrc_passive - qfrc_bias at a stage [N m]
        self._x = np.zeros((1, m.nv))  # M^-1 of it [rad/s^2]
        #: True spin axes (3, n) as MuJoCo compiled them; the truth for the estimators.
        self.G_B = spin_axes(m, lay)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, omega_BN_B=None, nu=None, q_BN=None) -> PlantState:
        omega, nu, q = initial_state(self.cfg, omega_BN_B, nu, q_BN)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self._q_BN] = q
        d.qvel[self._omega] = omega
        d.qvel[self._dofs] = nu
        mujoco.mj_forward(m, d)
        self._forwarded = True
        E = np.zeros((len(self._dofs), m.nv))
        E[np.arange(len(self._dofs)), self._dofs] = 1.0
        X = np.zeros_like(E)
        mujoco.mj_solveM(m, d, X, E)
        self._W = np.linalg.inv(X[:, self._dofs])
        self._W_ctrl = self._W / self._torque_per_ctrl[:, None]  # controls per wheel acceleration
        self._W_ctrl_rows = self._W_ctrl.tolist()
        self._act_list = self._act.tolist()
        # MjData's arrays stay where they are: views made once serve every stage.
        self._qfrc_passive, self._qfrc_bias, self._qvel, self._ctrl = d.qfrc_passive, d.qfrc_bias, d.qvel, d.ctrl
        self._nu_ref = nu.copy()
        self._hold = (not self._passive and self.environment is None
                      and np.linalg.norm(self._H_N()) <= ZERO_MOMENTUM)
        # The per-stage callback in C where it is built and covers the drive (no limits to clip to).
        compiled = kernel() if self._per_stage and not self._hold and not self._limited else None
        self._stage = None if compiled is None or len(self._dofs) > MAX_WHEELS else StageBinding(
            compiled, d, self._q_BN.start, self._omega.start, self._dofs, self._act, self._W_ctrl, self.dt,
            self.environment)
        #: Largest |achieved - commanded| mean wheel acceleration over one command [rad/s^2].
        self.drive_error_max_ = 0.0
        #: The same for the last command [rad/s^2].
        self.last_drive_error_ = 0.0
        #: Commands in which a speed or torque limit clipped the drive.
        self.clipped_commands_ = 0
        self._warnings = self._warning_counts()
        return self.state

    def _forward(self) -> None:
        if not self._forwarded:
            mujoco.mj_forward(self.model, self.data)
            self._forwarded = True

    def _H_N(self) -> np.ndarray:
        """Total angular momentum about the centre of mass (the subtree of the bus) [N m s], in N."""
        mujoco.mj_subtreeVel(self.model, self.data)  # a subtreeangmom sensor is not required
        return self.data.subtree_angmom[self._bus].copy()

    @property
    def state(self) -> PlantState:
        self._forward()
        d = self.data
        return PlantState(float(d.time), d.qvel[self._omega].copy(), d.qvel[self._w].copy(),
                          d.qpos[self._q_BN].copy(), self._H_N())

    # ------------------------------------------------------------------ drive
    def _set_torque(self, a_des: np.ndarray, h: float) -> bool:
        """Set hinge torques for the instantaneous wheel acceleration ``a_des``, within limits.

        ``h`` [s] is the time until the next update (for the speed limit). Returns whether a
        limit clipped the command.
        """
        self._forward()
        cfg, d, w = self.cfg, self.data, self._w
        if not self._limited:
            tau = self._torque_per_ctrl * d.ctrl[self._act] + self._W @ (a_des - d.qacc[w])
            d.ctrl[self._act] = tau / self._torque_per_ctrl
            return False
        nu = d.qvel[w]
        a = np.clip(a_des, (-cfg.max_wheel_speed - nu) / h, (cfg.max_wheel_speed - nu) / h)
        tau = self._torque_per_ctrl * d.ctrl[self._act] + self._W @ (a - d.qacc[w])
        tau_applied = np.clip(tau, -cfg.max_wheel_torque, cfg.max_wheel_torque)
        d.ctrl[self._act] = tau_applied / self._torque_per_ctrl
        return bool(np.any(a != a_des) or np.any(tau_applied != tau))

    def _stage_torque(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        """``mjcb_control``: the torque for ``a_des`` at an RK4 stage's state (time ``d.time``).

        MuJoCo calls it after the position and velocity stages, so ``qfrc_bias``,
        ``qfrc_passive`` and the factorised mass matrix belong to the stage, and before the
        actuation stage, so the torque it sets drives that stage.
        """
        f, x, w, cfg, dt = self._f, self._x, self._w, self.cfg, self.dt
        np.subtract(self._qfrc_passive, self._qfrc_bias, out=f[0])
        mujoco.mj_solveM(m, d, x, f)
        # Stages lie on the half-step grid; rounding to it drops the error d.time sums up.
        half = 0.5 * dt
        s = half * round((d.time - self._t0) / half)
        # a_des = u + (nu_ref + u s - nu) / dt on Python floats: NumPy's arithmetic, no arrays.
        a_des = [u + ((r + u * s) - v) / dt for u, r, v in zip(self._u_floats, self._nu_ref_floats,
                                                                self._qvel[w].tolist())]
        if not self._limited:
            # W_ctrl (a_des - x_w) term by term, left to right: the compiled callback's arithmetic.
            error, ctrl = [a - xa for a, xa in zip(a_des, x[0, w].tolist())], self._ctrl
            for i, row in zip(self._act_list, self._W_ctrl_rows):
                c = 0.0
                for W_ij, e_j in zip(row, error):
                    c += W_ij * e_j
                ctrl[i] = c
            return
        a_des, nu = np.array(a_des), self._qvel[w]
        a = np.clip(a_des, (-cfg.max_wheel_speed - nu) / self.dt, (cfg.max_wheel_speed - nu) / self.dt)
        tau = self._W @ (a - self._x[0, w])
        tau_applied = np.clip(tau, -cfg.max_wheel_torque, cfg.max_wheel_torque)
        d.ctrl[self._act] = tau_applied / self._torque_per_ctrl
        self._stage_clipped |= bool(np.any(a != a_des) or np.any(tau_applied != tau))

    def _external_torque(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        """``mjcb_passive``: add the environment's torque in B at the stage's time and attitude."""
        t0, t1, t2 = self.environment.torque_at_quaternion(d.time, d.qpos[self._q_BN])
        f, i = self._qfrc_passive, self._omega.start
        f[i] += t0
        f[i + 1] += t1
        f[i + 2] += t2

    def step(self, nu_dot_cmd, duration: float) -> PlantState:
        if self.environment is None:
            self._advance(nu_dot_cmd, duration)
            return self.state
        self._forwarded = False  # a forward pass without the torque holds stale accelerations
        if self._stage is not None:  # the compiled stage callback adds the torque itself
            self._advance(nu_dot_cmd, duration)
        else:
            mujoco.set_mjcb_passive(self._external_torque)
            try:
                self._advance(nu_dot_cmd, duration)
            finally:
                mujoco.set_mjcb_passive(None)  # global, as the control callback
        # The state is positions and velocities, which no force changes: its forward pass needs no
        # torque (and the next step, which reads accelerations, forwards again with it).
        state = self.state
        self._forwarded = False
        return state

    def _advance(self, nu_dot_cmd, duration: float) -> None:
        u = np.asarray(nu_dot_cmd, dtype=float)
        if u.shape != (self.cfg.n_wheels,) or not np.all(np.isfinite(u)):
            raise ValueError(f"wheel command must be {self.cfg.n_wheels} finite numbers, got {u}")
        nsteps = steps_in(duration, self.dt)
        m, d = self.model, self.data
        nu_start = d.qvel[self._w].copy()
        if self._hold:
            clipped = self._set_torque(u + (self._nu_ref - nu_start) / duration, duration)
            _step(m, d, nsteps)
            self._forwarded = False
        elif self._per_stage:
            self._t0, self._stage_clipped = d.time, False
            if self._stage is not None:
                self._stage.command(d.time, u, self._nu_ref, d.time + duration)
                callback = self._stage.kernel.callback
            else:
                self._u_floats, self._nu_ref_floats = u.tolist(), self._nu_ref.tolist()
                callback = self._stage_torque
            mujoco.set_mjcb_control(callback)
            try:
                _step(m, d, nsteps)
            finally:
                mujoco.set_mjcb_control(None)  # the callback is global: other models must not see it
            if self._stage is not None:
                self._stage.check()
            self._forwarded = False
            clipped = self._stage_clipped
        else:
            clipped = False
            nu_ref = self._nu_ref.copy()
            for _ in range(nsteps):
                clipped |= self._set_torque(u + (nu_ref - d.qvel[self._w]) / self.dt, self.dt)
                mujoco.mj_step(m, d)
                self._forwarded = False
                nu_ref += u * self.dt
        self._check_warnings()
        nu_end = d.qvel[self._w]
        # Anti-windup: after a clipped command, track from where the wheels really are.
        self._nu_ref = nu_end.copy() if clipped else self._nu_ref + u * duration
        self.clipped_commands_ += clipped
        self.last_drive_error_ = float(np.abs((nu_end - nu_start) / duration - u).max())
        self.drive_error_max_ = max(self.drive_error_max_, self.last_drive_error_)

    # ------------------------------------------------------------------ health
    def _warning_counts(self) -> np.ndarray:
        return self.data.warning.number.copy()

    def _check_warnings(self) -> None:
        counts = self.data.warning.number
        if not (counts > self._warnings).any():  # the usual case, checked once per command
            return
        new = np.flatnonzero(counts > self._warnings)
        self._warnings = counts.copy()
        names = [mujoco.mjtWarning(int(i)).name for i in new]
        what = " and ".join(WARNINGS.get(n, n) for n in names)
        raise PlantInstability(f"the MuJoCo simulation diverged at t = {self.data.time:.3f} s ({what} became NaN or "
                               f"huge: {', '.join(names)}): give a smaller physics step than {self.dt:g} s "
                               "(physics_dt, --dt, or the MJCF's timestep), or gentler rates and torques")
