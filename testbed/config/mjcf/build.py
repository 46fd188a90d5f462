"""MJCF of the spacecraft built from a configuration with MjSpec, or compiled from a user's file.

Built (:func:`build_spec`): each wheel body is oriented with ``zaxis`` = its true spin axis,
so its hinge axis is the body z axis and its inertia is diagonal (I_t, I_t, I_s) there. The
bus body carries the rest of the locked inertia, ``SpacecraftConfig.bus_inertia_B()``, with
its centre of mass placed so that the system centre of mass is the bus-frame origin.

MuJoCo's compiler refuses principal moments that violate A + B >= C. A configuration that
explicitly allows such an inertia (the paper's) is compiled with a placeholder bus inertia;
the exact principal moments and frame go into ``<custom><numeric name="exact_bus_inertia">``
and are written into ``model.body_inertia``/``body_iquat`` after compiling, followed by
``mj_setConst`` (:func:`testbed.config.mjcf.read.apply_exact_bus_inertia`).

A spacecraft read from an MJCF file (``SpacecraftConfig.mjcf``) is compiled from that file
itself, not rebuilt: the truth is exactly the user's model (:mod:`testbed.config.mjcf.read`).

:func:`model_xml` is the MJCF at full precision (``compiler.savecompiled = false``: every
number as held, 17 significant digits), so loading a shipped model is running its preset;
``testbed export-model`` writes it (:func:`testbed.api.recordings.export_model`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from testbed.config.mjcf.read import (EXACT_BUS_INERTIA, apply_exact_bus_inertia, compile_mjcf, spacecraft_from_model,
                                     wheel_layout)
from testbed.config.spacecraft import SpacecraftConfig

BUS = "bus"
IMU_SITE = "imu"
INTEGRATORS = {"RK4": mujoco.mjtIntegrator.mjINT_RK4, "Euler": mujoco.mjtIntegrator.mjINT_EULER}


def wheel_name(i: int) -> str:
    return f"wheel{i + 1}"


@dataclass(frozen=True)
class BusInertia:
    """Principal decomposition of the bus inertia: ``I = C diag(moments) C^T``, C = R(iquat)."""

    moments: np.ndarray  # (3,) [kg m^2]
    iquat: np.ndarray  # (4,) wxyz, principal frame in the bus frame

    @classmethod
    def of(cls, I_B: np.ndarray) -> "BusInertia":
        moments, C = np.linalg.eigh(0.5 * (I_B + I_B.T))
        if np.linalg.det(C) < 0:
            C[:, 0] = -C[:, 0]
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, C.reshape(-1))
        return cls(moments=moments, iquat=quat)


def build_spec(cfg: SpacecraftConfig, dt: float = 0.01, integrator: str = "RK4") -> mujoco.MjSpec:
    """MjSpec of ``cfg``. With a non-physical bus the bus inertia is a placeholder and the exact
    one is in the numeric ``exact_bus_inertia`` (principal moments, then iquat)."""
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {sorted(INTEGRATORS)}, got {integrator!r}")
    spec = mujoco.MjSpec()
    spec.modelname = f"spacecraft_{cfg.name}"
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.saveinertial = True
    spec.option.timestep = dt
    spec.option.integrator = INTEGRATORS[integrator]
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT

    bus_I = BusInertia.of(cfg.bus_inertia_B())
    bus = spec.worldbody.add_body(name=BUS, pos=[0, 0, 0])
    bus.add_freejoint(name="bus_free")
    bus.mass = cfg.bus_mass
    bus.ipos = cfg.bus_com_B()
    bus.iquat = bus_I.iquat
    # Placeholder satisfying the triangle inequality; the exact moments go in after compiling.
    bus.inertia = bus_I.moments if cfg.is_physical else np.full(3, bus_I.moments.mean())
    bus.explicitinertial = True
    if not cfg.is_physical:
        spec.add_numeric(name=EXACT_BUS_INERTIA, data=np.concatenate([bus_I.moments, bus_I.iquat]), size=7)
    bus.add_site(name=IMU_SITE, pos=[0, 0, 0])
    half = 0.5 * np.sqrt(np.maximum(bus_I.moments.sum() / 2 - bus_I.moments, 1e-6) * 6 / cfg.bus_mass)
    bus.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=half, contype=0, conaffinity=0, rgba=[0.7, 0.7, 0.75, 0.4])

    wheels = zip(cfg.G_B.T, cfg.positions_B, cfg.wheel_mass_array, cfg.I_transverse_array, cfg.I_w_array)
    for i, (a, r, mass, I_t, I_s) in enumerate(wheels):
        w = bus.add_body(name=wheel_name(i), pos=r)
        w.alt.type = mujoco.mjtOrientation.mjORIENTATION_ZAXIS
        w.alt.zaxis = a
        w.mass = mass
        w.ipos = [0, 0, 0]
        w.iquat = [1, 0, 0, 0]
        w.inertia = [I_t, I_t, I_s]
        w.explicitinertial = True
        w.add_joint(name=f"{wheel_name(i)}_hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1],
                    damping=cfg.wheel_viscous_friction, frictionloss=cfg.wheel_coulomb_friction)
        w.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.08, 0.02, 0], contype=0, conaffinity=0,
                   rgba=[0.2, 0.4, 0.9, 1])
        act = spec.add_actuator(name=f"{wheel_name(i)}_motor", target=f"{wheel_name(i)}_hinge",
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_motor()
        if np.isfinite(cfg.max_wheel_torque):
            act.ctrllimited = True
            act.ctrlrange = [-cfg.max_wheel_torque, cfg.max_wheel_torque]
        spec.add_sensor(name=f"{wheel_name(i)}_rate", type=mujoco.mjtSensor.mjSENS_JOINTVEL,
                        objtype=mujoco.mjtObj.mjOBJ_JOINT, objname=f"{wheel_name(i)}_hinge")

    spec.add_sensor(name="omega_BN_B", type=mujoco.mjtSensor.mjSENS_GYRO,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname=IMU_SITE)
    spec.add_sensor(name="q_BN", type=mujoco.mjtSensor.mjSENS_FRAMEQUAT,
                    objtype=mujoco.mjtObj.mjOBJ_BODY, objname=BUS)
    spec.add_sensor(name="H_N", type=mujoco.mjtSensor.mjSENS_SUBTREEANGMOM,
                    objtype=mujoco.mjtObj.mjOBJ_BODY, objname=BUS)
    return spec


def build_model(cfg: SpacecraftConfig, dt: float | None = None, integrator: str | None = None) -> mujoco.MjModel:
    """Compiled MuJoCo model of ``cfg`` whose locked inertia is exactly ``cfg.J_B``.

    A configuration built here gets ``dt`` [s] (default 0.01) and ``integrator`` (default
    "RK4"). One read from an MJCF file is compiled from it, with the file's time step and
    integrator unless ``dt`` or ``integrator`` is given; it must still match the file.
    """
    if cfg.mjcf is None:
        model = build_spec(cfg, 0.01 if dt is None else dt, "RK4" if integrator is None else integrator).compile()
        apply_exact_bus_inertia(model, model.body(BUS).id)
        return model
    if integrator is not None and integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {sorted(INTEGRATORS)}, got {integrator!r}")
    model = compile_mjcf(cfg.mjcf)
    _require_same(cfg, spacecraft_from_model(model, cfg.mjcf))
    if dt is not None:
        model.opt.timestep = dt
    if integrator is not None:
        model.opt.integrator = INTEGRATORS[integrator]
    return model


def _require_same(cfg: SpacecraftConfig, read: SpacecraftConfig) -> None:
    """Refuse a configuration changed after it was read from its MJCF (the truth would differ)."""
    def close(a, b) -> bool:  # to 1e-12 of the largest entry; inf equals inf
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        finite = np.abs(b[np.isfinite(b)])
        scale = finite.max() if finite.size else 1.0
        return a.shape == b.shape and bool(np.all(np.isclose(a, b, rtol=0, atol=1e-12 * scale)))

    for field in ("J_B_array", "G_B", "I_w_array", "max_wheel_torque", "wheel_coulomb_friction",
                  "wheel_viscous_friction"):
        if not close(getattr(cfg, field), getattr(read, field)):
            raise ValueError(f"spacecraft {cfg.name!r}: {field.removesuffix('_array')} differs from its MJCF file "
                             f"{cfg.mjcf}; the truth is the file: edit the file, or give the filter's model in [model]")


def model_xml(cfg: SpacecraftConfig) -> str:
    """``cfg`` as MJCF text at full precision, with a header saying how to load it."""
    spec = build_spec(cfg)
    spec.compiler.savecompiled = False  # every number as held, not 6 significant digits
    spec.comment = _header(cfg, spec)
    return spec.to_xml()


def _header(cfg: SpacecraftConfig, spec: mujoco.MjSpec) -> str:
    lines = [f"Spacecraft {cfg.name!r}: {cfg.note}",
             f"Written by `testbed export-model {cfg.name} FILE.xml` at full precision.",
             "Bus: the body with the free joint. Wheels: the hinges, in order, each driven by one motor."]
    if not cfg.is_physical:
        placeholder = locked_inertia(spec.compile())  # before the exact inertia goes in
        lines += [
            "The bus <inertial> below is a PLACEHOLDER: this J violates the triangle inequality,",
            "which MuJoCo's compiler refuses and no rigid body has. Loaded in plain MuJoCo, the model has",
            f"the placeholder: a locked inertia of about diag({', '.join(f'{x:.2g}' for x in np.diag(placeholder))}) kg m^2 "
            f"(diagonal {', '.join(f'{x:.4g}' for x in np.diag(placeholder))}),",
            f"not diag({', '.join(f'{x:g}' for x in np.diag(cfg.J_B_array))}).",
            f'The exact bus principal moments and frame (iquat) are in <numeric name="{EXACT_BUS_INERTIA}">.',
            "The testbed applies them itself (a scenario's [spacecraft] mjcf, or the mjcf option of testbed run).",
            "In plain MuJoCo, one line of Python:",
            f'import mujoco; m = mujoco.MjModel.from_xml_path("FILE.xml"); d = m.numeric("{EXACT_BUS_INERTIA}").data; '
            f'b = m.body("{BUS}"); b.inertia[:], b.iquat[:] = d[:3], d[3:]; mujoco.mj_setConst(m, mujoco.MjData(m))',
            "Without that line, plain MuJoCo simulates the placeholder.",
        ]
    return "\n     ".join(line.replace("--", "-") for line in lines)  # "--" may not appear in an XML comment


def locked_inertia(model: mujoco.MjModel) -> np.ndarray:
    """Locked inertia (3, 3) [kg m^2] about the system centre of mass, bus frame, from the mass matrix.

    The rotational block of the free joint's mass matrix is the locked inertia about the bus
    origin; the parallel-axis term of the total mass moves it to the centre of mass. A second
    computation beside the reader's sum over bodies.
    """
    lay = wheel_layout(model)
    data = mujoco.MjData(model)
    adr = model.jnt_qposadr[lay.free]
    data.qpos[adr:adr + 7] = [0, 0, 0, 1, 0, 0, 0]
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    dof = model.jnt_dofadr[lay.free]
    c = data.subtree_com[lay.bus]
    return M[dof + 3:dof + 6, dof + 3:dof + 6] - model.body_subtreemass[lay.bus] * (c @ c * np.eye(3) - np.outer(c, c))
