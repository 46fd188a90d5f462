"""A spacecraft read from an MJCF file: the user's own MuJoCo model as the truth.

The file is compiled by MuJoCo and every number is read from the compiled model, so the
truth is exactly the user's model and the analytic twin, the estimator and the planner get
its spin axes, inertias and masses. MJCF lives in ``config`` because a scenario file names
the MJCF (``[spacecraft] mjcf``): reading it is reading configuration.

What the reader looks for
-------------------------
* **the bus**: the one body with a free joint (``<freejoint/>``). Its body frame is the bus
  frame B of the testbed.
* **the wheels**: every hinge joint, in the model's order (the order of the XML). A wheel's
  hinge is the only joint of its body, the rotor; the rotor has no child bodies, hangs from
  the bus directly or through bodies without joints, is axisymmetric about its hinge (its
  inertia ``I_t (I - a a^T) + I_s a a^T`` to 1e-6 of its trace, its centre of mass on the
  axis to 1e-9 m) and is driven by exactly one actuator: a torque motor (``<motor>``, or a
  ``<general>`` with a fixed gain and no bias or dynamics), torque = gear x gain x ctrl.
* **everything else** in the bus's subtree: bodies without joints (bus structure, solar
  arrays, brackets), fixed to the bus and counted in J. Bodies fixed to the world are
  ignored (with contacts off, nothing touches them).

Read from the compiled model, with the bus at rest at the origin (B = world) and every hinge
at its reference angle: the spin axes in B; each wheel's spin inertia ``I_w`` (a^T I a) and
transverse inertia; the masses; the wheel centres and the locked inertia ``J_B`` of the whole
spacecraft about its centre of mass, in B; the torque limit (a symmetric ``ctrlrange``) and
the hinge friction (``frictionloss``, ``damping``), which must be the same on every wheel.
The truth runs with the file's own ``<option>`` time step and integrator.

Refused, each with one line naming what to change (:class:`MjcfError`, a ValueError): a
file MuJoCo cannot compile (its message); no free joint or more than one; fewer than four
hinge wheels; a slide or ball joint; a wheel that is not axisymmetric, is unbalanced, has a
limit, a spring, armature, children, no actuator or two; an actuator that is not a torque
motor on a wheel; gravity, contacts, fluid forces, equality constraints, tendons or flexes;
axes that do not span R^3; a model that warns at its first step.

A model whose inertia no rigid body has (the paper's) cannot be written in MJCF: MuJoCo's
compiler refuses principal moments that violate A + B >= C. ``testbed export-model`` writes
a placeholder bus inertia and the exact principal moments in
``<custom><numeric name="exact_bus_inertia">``; :func:`compile_mjcf` writes them into the
compiled model (``body_inertia``, then ``mj_setConst``). Plain MuJoCo gets the placeholder.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from testbed.config.mjcf.source import check_options, check_source, mujoco_message
from testbed.config.spacecraft import SpacecraftConfig
from testbed.geometry import check_wheel_set, rows_from_axes, triangle_problem

EXACT_BUS_INERTIA = "exact_bus_inertia"
AXISYMMETRY_RTOL = 1e-6  # rotor inertia off I_t (I - a a^T) + I_s a a^T, relative to its trace
BALANCE_TOL = 1e-9  # [m] rotor centre of mass off its hinge axis
EQUAL_RTOL = 1e-12  # per-wheel limits and frictions that must be one value


class MjcfError(ValueError):
    """An MJCF file that cannot be the testbed's truth; the message names the file and the fix."""


@dataclass(frozen=True)
class WheelLayout:
    """Where the bus and the wheels are in a compiled model (ids into its arrays).

    bus : body id of the bus; free : its free joint's id; hinges, rotors, actuators : (n,)
    joint, body and actuator ids of the wheels, in the model's order; torque_per_ctrl : (n,)
    gear x gain of each wheel's motor [N m per unit ctrl].
    """

    bus: int
    free: int
    hinges: tuple
    rotors: tuple
    actuators: tuple
    torque_per_ctrl: np.ndarray


def compile_mjcf(path: str | Path) -> mujoco.MjModel:
    """Compile the MJCF at ``path``, with the exact bus inertia when the file carries one.

    Raises :class:`MjcfError` where the file or an include is not a regular file or too large,
    with MuJoCo's message in the user's words when it does not compile, and where its time
    step or integrator cannot be used (:mod:`testbed.config.mjcf.source`).
    """
    path = Path(path)
    check_source(path, MjcfError)
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as e:
        raise MjcfError(f"{path}: MuJoCo cannot compile it: {mujoco_message(e)}") from None
    check_options(model, path, MjcfError)
    apply_exact_bus_inertia(model, wheel_layout(model, path).bus, path)
    return model


def apply_exact_bus_inertia(model: mujoco.MjModel, bus: int, where: str | Path = "model") -> None:
    """Write the numeric ``exact_bus_inertia`` (principal moments (3,) [kg m^2], then the principal
    frame's quaternion iquat (4,), wxyz) into body ``bus`` of a compiled model, if it has one."""
    if EXACT_BUS_INERTIA not in [model.numeric(i).name for i in range(model.nnumeric)]:
        return
    data = np.array(model.numeric(EXACT_BUS_INERTIA).data, dtype=float)
    if data.shape != (7,) or not np.all(data[:3] > 0) or not np.isclose(np.linalg.norm(data[3:]), 1.0):
        raise MjcfError(f"{where}: <numeric name={EXACT_BUS_INERTIA!r}> must hold three positive principal "
                        "moments and a unit quaternion (7 numbers)")
    model.body_inertia[bus] = data[:3]
    model.body_iquat[bus] = data[3:]
    mujoco.mj_setConst(model, mujoco.MjData(model))


def _name(model: mujoco.MjModel, kind: str, i: int) -> str:
    name = getattr(model, kind)(i).name
    return repr(name) if name else f"#{i}"


def _ancestors(model: mujoco.MjModel, body: int) -> list[int]:
    """Bodies from ``body``'s parent up to the world (id 0)."""
    out = []
    while body != 0:
        body = int(model.body_parentid[body])
        out.append(body)
    return out


def wheel_layout(model: mujoco.MjModel, where: str | Path = "model") -> WheelLayout:
    """Find the bus and the wheels of ``model`` (conventions in the module docstring).

    ``where`` names the model in errors. Raises :class:`MjcfError`.
    """
    types = model.jnt_type
    free = np.flatnonzero(types == mujoco.mjtJoint.mjJNT_FREE)
    if free.size != 1:
        bodies = ", ".join(_name(model, "body", int(model.jnt_bodyid[j])) for j in free)
        raise MjcfError(f"{where}: {'no free joint' if free.size == 0 else f'{free.size} free joints ({bodies})'}; "
                        "the bus must be the one body with a <freejoint/>")
    free = int(free[0])
    bus = int(model.jnt_bodyid[free])
    for j in np.flatnonzero((types != mujoco.mjtJoint.mjJNT_FREE) & (types != mujoco.mjtJoint.mjJNT_HINGE)):
        kind = mujoco.mjtJoint(int(types[j])).name.removeprefix("mjJNT_").lower()
        raise MjcfError(f"{where}: joint {_name(model, 'joint', int(j))} is a {kind} joint; "
                        "the spacecraft is a free bus with hinge wheels")
    hinges = [int(j) for j in np.flatnonzero(types == mujoco.mjtJoint.mjJNT_HINGE)]
    if len(hinges) < 4:
        raise MjcfError(f"{where}: {len(hinges)} hinge wheels; null motion needs at least 4")
    rotors = []
    for j in hinges:
        body, name = int(model.jnt_bodyid[j]), _name(model, "joint", j)
        if bus not in _ancestors(model, body):
            raise MjcfError(f"{where}: hinge {name} is not on a body fixed to the bus {_name(model, 'body', bus)}")
        if model.body_jntnum[body] != 1:
            raise MjcfError(f"{where}: the body of hinge {name} has {model.body_jntnum[body]} joints; a wheel has one")
        if np.any(model.body_parentid == body):  # so no wheel sits on another
            raise MjcfError(f"{where}: the wheel body of hinge {name} has child bodies; put them beside it on the bus")
        rotors.append(body)
    actuators, gains = [], []
    for j in hinges:
        act = [int(a) for a in range(model.nu) if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
               and model.actuator_trnid[a, 0] == j]
        if len(act) != 1:
            raise MjcfError(f"{where}: hinge {_name(model, 'joint', j)} has {'no actuator' if not act else f'{len(act)} actuators'}; "
                            "give each wheel one <motor>")
        actuators.append(act[0])
    for a in range(model.nu):
        name = _name(model, "actuator", a)
        if a not in actuators:
            raise MjcfError(f"{where}: actuator {name} does not drive a wheel hinge; the wheel motors are the only actuators")
        if (model.actuator_dyntype[a] != mujoco.mjtDyn.mjDYN_NONE or model.actuator_gaintype[a] != mujoco.mjtGain.mjGAIN_FIXED
                or model.actuator_biastype[a] != mujoco.mjtBias.mjBIAS_NONE):
            raise MjcfError(f"{where}: actuator {name} is not a torque motor; use <motor> (fixed gain, no bias, no dynamics)")
        if model.actuator_forcelimited[a]:
            raise MjcfError(f"{where}: actuator {name} has a forcerange; give the torque limit as its ctrlrange")
    for a in actuators:
        gains.append(float(model.actuator_gear[a, 0] * model.actuator_gainprm[a, 0]))
        if gains[-1] == 0:
            raise MjcfError(f"{where}: actuator {_name(model, 'actuator', a)} has zero gear or gain")
    return WheelLayout(bus, free, tuple(hinges), tuple(rotors), tuple(actuators), np.array(gains))


def _check_environment(model: mujoco.MjModel, where) -> None:
    """Refuse anything that puts an external force or a constraint on the spacecraft."""
    opt = model.opt
    if np.any(opt.gravity != 0):
        raise MjcfError(f"{where}: gravity is on ({' '.join(f'{g:g}' for g in opt.gravity)}); "
                        'set <option gravity="0 0 0">')
    if not opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT:
        colliding = np.flatnonzero((model.geom_contype != 0) | (model.geom_conaffinity != 0))
        if colliding.size or model.npair:
            what = f"geom {_name(model, 'geom', int(colliding[0]))} can collide" if colliding.size else "contact pairs"
            raise MjcfError(f'{where}: contacts are on ({what}); add <flag contact="disable"/> to <option>')
    if opt.density or opt.viscosity:
        raise MjcfError(f"{where}: fluid forces are on (density {opt.density:g}, viscosity {opt.viscosity:g}); set both to 0")
    for count, what in ((model.neq, "equality constraints"), (model.ntendon, "tendons"), (model.nflex, "flexes")):
        if count:
            raise MjcfError(f"{where}: {count} {what}; the spacecraft is a free bus with hinge wheels and nothing else")


def _check_hinges(model: mujoco.MjModel, lay: WheelLayout, where) -> None:
    dofs = model.jnt_dofadr
    bus_dofs = slice(dofs[lay.free], dofs[lay.free] + 6)
    if np.any(model.dof_damping[bus_dofs]) or np.any(model.dof_frictionloss[bus_dofs]) or np.any(model.dof_armature[bus_dofs]):
        raise MjcfError(f"{where}: the bus's free joint has damping, friction or armature: an external torque; remove it")
    for j in lay.hinges:
        name = _name(model, "joint", j)
        if model.jnt_limited[j]:
            raise MjcfError(f"{where}: hinge {name} has a limit (range); a reaction wheel turns freely")
        if model.jnt_stiffness[j]:
            raise MjcfError(f"{where}: hinge {name} has a spring (stiffness {model.jnt_stiffness[j]:g}); remove it")
        if model.dof_armature[dofs[j]]:
            raise MjcfError(f"{where}: hinge {name} has armature; put the rotor's inertia in the wheel body")


def _common(values: np.ndarray, what: str, where) -> float:
    """One value for every wheel."""
    if np.any(np.abs(values - values[0]) > EQUAL_RTOL * np.abs(values).max()):
        raise MjcfError(f"{where}: {what} differ between wheels ({', '.join(f'{v:g}' for v in values)}); "
                        "the testbed models one value for every wheel")
    return float(values[0])


def _torque_limit(model: mujoco.MjModel, lay: WheelLayout, where) -> float:
    limits = []
    for a, gain in zip(lay.actuators, lay.torque_per_ctrl):
        if not model.actuator_ctrllimited[a]:
            limits.append(np.inf)
            continue
        lo, hi = model.actuator_ctrlrange[a]
        if lo != -hi:
            raise MjcfError(f"{where}: actuator {_name(model, 'actuator', a)} has ctrlrange {lo:g} {hi:g}; "
                            "make it symmetric")
        limits.append(hi * abs(gain))
    limits = np.array(limits)
    if np.all(np.isinf(limits)):
        return np.inf
    if np.any(np.isinf(limits)):
        raise MjcfError(f"{where}: some wheel motors have a ctrlrange and some do not; give all or none")
    return _common(limits, "the motor torque limits (ctrlrange x gear x gain)", where)


def _rotation_in_bus(model: mujoco.MjModel, body: int, bus: int) -> np.ndarray:
    """Rotation matrix (3, 3) of ``body``'s frame in the bus frame, from the bodies' quaternions."""
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, model.body_quat[body])
    R = R.reshape(3, 3)
    for b in _ancestors(model, body)[:-1]:
        if b == bus:
            break
        P = np.empty(9)
        mujoco.mju_quat2Mat(P, model.body_quat[b])
        R = P.reshape(3, 3) @ R
    return R


def spin_axes(model: mujoco.MjModel, lay: WheelLayout) -> np.ndarray:
    """Compiled (unit) spin axes (3, n) of the wheels in the bus frame."""
    return np.column_stack([_rotation_in_bus(model, b, lay.bus) @ model.jnt_axis[j]
                            for j, b in zip(lay.hinges, lay.rotors)])


def _bus_at_origin(model: mujoco.MjModel, lay: WheelLayout) -> mujoco.MjData:
    """Kinematics with the bus at rest at the world origin (world = bus frame), hinges at qpos0."""
    data = mujoco.MjData(model)
    adr = model.jnt_qposadr[lay.free]
    data.qpos[adr:adr + 7] = [0, 0, 0, 1, 0, 0, 0]
    mujoco.mj_kinematics(model, data)
    return data


def _subtree(model: mujoco.MjModel, bus: int) -> list[int]:
    return [b for b in range(1, model.nbody) if b == bus or bus in _ancestors(model, b)]


def _rotor_inertia(model: mujoco.MjModel, hinge: int, rotor: int, where) -> tuple[float, float]:
    """Spin and transverse inertia [kg m^2] of a rotor axisymmetric about its hinge, else MjcfError.

    Read in the rotor's principal frame: with the hinge along a principal axis (the usual
    case) the spin inertia is that principal moment exactly, as written in the file.
    """
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, model.body_iquat[rotor])
    u = R.reshape(3, 3).T @ model.jnt_axis[hinge]  # hinge axis in the principal frame
    moments = model.body_inertia[rotor]
    k = int(np.argmax(np.abs(u)))
    if np.abs(np.abs(u) - np.eye(3)[k]).max() <= 1e-12:
        spin, transverse = float(moments[k]), float(np.delete(moments, k).mean())
    else:
        spin = float(u @ (moments * u))
        transverse = 0.5 * (float(moments.sum()) - spin)
    axisymmetric = transverse * np.eye(3) + (spin - transverse) * np.outer(u, u)
    if np.abs(np.diag(moments) - axisymmetric).max() > AXISYMMETRY_RTOL * moments.sum():
        raise MjcfError(f"{where}: the wheel of hinge {_name(model, 'joint', hinge)} is not axisymmetric about "
                        "its hinge (its inertia must be diag(I_t, I_t, I_s) with the hinge along the I_s axis)")
    return spin, transverse


def _check_first_step(model: mujoco.MjModel, where) -> None:
    """One step from the model's own initial state with the motors off: no MuJoCo warning."""
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data)
    warned = [mujoco.mjtWarning(i).name for i, w in enumerate(data.warning) if w.number]
    if warned:
        raise MjcfError(f"{where}: MuJoCo warns at the first step ({', '.join(warned)}); fix the model's initial state")


def spacecraft_from_model(model: mujoco.MjModel, path: str | Path) -> SpacecraftConfig:
    """The :class:`SpacecraftConfig` of a compiled model (checks and readings in the module docstring)."""
    where = Path(path)
    lay = wheel_layout(model, where)
    _check_environment(model, where)
    _check_hinges(model, lay, where)
    G_B = spin_axes(model, lay)
    try:
        check_wheel_set(G_B)
    except ValueError as e:
        raise MjcfError(f"{where}: {e}") from None
    _check_first_step(model, where)

    data = _bus_at_origin(model, lay)
    bodies = _subtree(model, lay.bus)
    mass = model.body_mass[bodies]
    com_B = mass @ data.xipos[bodies] / mass.sum()
    J_B = np.zeros((3, 3))
    for b in bodies:
        R, r = data.ximat[b].reshape(3, 3), data.xipos[b] - com_B
        J_B += (R * model.body_inertia[b]) @ R.T + model.body_mass[b] * (r @ r * np.eye(3) - np.outer(r, r))
    J_B = 0.5 * (J_B + J_B.T)

    I_s, I_t = [], []
    for i, (j, b) in enumerate(zip(lay.hinges, lay.rotors)):
        spin, transverse = _rotor_inertia(model, j, b, where)
        a, r = G_B[:, i], data.xipos[b] - data.xanchor[j]
        if np.linalg.norm(r - (r @ a) * a) > BALANCE_TOL:
            raise MjcfError(f"{where}: the wheel of hinge {_name(model, 'joint', j)} has its centre of mass "
                            f"{np.linalg.norm(r - (r @ a) * a):.3g} m off its hinge axis; balance it")
        I_s.append(spin)
        I_t.append(transverse)

    rotor_mass = model.body_mass[list(lay.rotors)]
    dofs = model.jnt_dofadr[list(lay.hinges)]
    physical = triangle_problem(J_B) is None
    return SpacecraftConfig(
        name=where.stem,
        J_B=tuple(tuple(float(x) for x in row) for row in J_B),
        spin_axes_B=rows_from_axes(G_B),
        I_w=_per_wheel(I_s),
        I_transverse=_per_wheel(I_t),
        wheel_mass=_per_wheel(rotor_mass),
        wheel_positions_B=tuple(tuple(float(x) for x in data.xipos[b] - com_B) for b in lay.rotors),
        bus_mass=float(mass.sum() - rotor_mass.sum()),
        max_wheel_torque=_torque_limit(model, lay, where),
        wheel_coulomb_friction=_common(model.dof_frictionloss[dofs], "the hinge frictionloss values", where),
        wheel_viscous_friction=_common(model.dof_damping[dofs], "the hinge damping values", where),
        allow_nonphysical_inertia=not physical,
        mjcf=str(Path(path).resolve()),
        note=f"read from {path}" + ("" if physical else f" with its {EXACT_BUS_INERTIA} (no rigid body has this J)"),
    )


def _per_wheel(values) -> float | tuple:
    """One float when every wheel has the same value, else a tuple of floats."""
    values = [float(v) for v in values]
    return values[0] if all(v == values[0] for v in values) else tuple(values)


def read_mjcf(path: str | Path) -> SpacecraftConfig:
    """Compile the MJCF at ``path``, check it and read the spacecraft (module docstring)."""
    model = compile_mjcf(path)
    try:
        return spacecraft_from_model(model, path)
    except MjcfError:
        raise
    except ValueError as e:  # a reading that SpacecraftConfig refuses, e.g. a bus lighter than its wheels
        raise MjcfError(f"{path}: {e}") from None
