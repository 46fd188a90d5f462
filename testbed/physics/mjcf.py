"""MJCF/MjSpec construction of the spacecraft: a free bus and n hinge-driven wheels.

Each wheel body is oriented with ``zaxis`` = its true spin axis, so its hinge axis is the
body z axis and its inertia is diagonal (I_t, I_t, I_s) there. The bus body carries the
rest of the locked inertia, ``SpacecraftConfig.bus_inertia_B()``, with its centre of mass
placed so that the system centre of mass is the bus-frame origin.

MuJoCo's compiler refuses principal moments that violate A + B >= C. A configuration that
explicitly allows such an inertia (the paper's) is compiled with a placeholder bus inertia,
and the exact one is then written into ``model.body_inertia``/``body_iquat`` followed by
``mj_setConst`` (see NOTES-pinned-versions.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from testbed.config.spacecraft import SpacecraftConfig
from testbed.outputs import write_bytes_atomic

MODELS_DIR = Path(__file__).resolve().parents[2] / "models"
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
    """MjSpec of ``cfg``. With a non-physical bus the bus inertia is a placeholder."""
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
    bus.add_site(name=IMU_SITE, pos=[0, 0, 0])
    half = 0.5 * np.sqrt(np.maximum(bus_I.moments.sum() / 2 - bus_I.moments, 1e-6) * 6 / cfg.bus_mass)
    bus.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=half, contype=0, conaffinity=0, rgba=[0.7, 0.7, 0.75, 0.4])

    for i, (a, r) in enumerate(zip(cfg.G_B.T, cfg.positions_B)):
        w = bus.add_body(name=wheel_name(i), pos=r)
        w.alt.type = mujoco.mjtOrientation.mjORIENTATION_ZAXIS
        w.alt.zaxis = a
        w.mass = cfg.wheel_mass
        w.ipos = [0, 0, 0]
        w.iquat = [1, 0, 0, 0]
        w.inertia = [cfg.I_transverse, cfg.I_transverse, cfg.I_w]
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


def set_exact_bus_inertia(model: mujoco.MjModel, cfg: SpacecraftConfig) -> None:
    """Write the exact bus inertia into a compiled model and recompute derived constants."""
    bus_I = BusInertia.of(cfg.bus_inertia_B())
    bid = model.body(BUS).id
    model.body_inertia[bid] = bus_I.moments
    model.body_iquat[bid] = bus_I.iquat
    data = mujoco.MjData(model)
    mujoco.mj_setConst(model, data)


def build_model(cfg: SpacecraftConfig, dt: float = 0.01, integrator: str = "RK4") -> mujoco.MjModel:
    """Compiled MuJoCo model of ``cfg`` whose locked inertia is exactly ``cfg.J_B``."""
    model = build_spec(cfg, dt, integrator).compile()
    if not cfg.is_physical:
        set_exact_bus_inertia(model, cfg)
    return model


def load_model_file(path: str | Path, cfg: SpacecraftConfig) -> mujoco.MjModel:
    """Load an MJCF written by :func:`export_model` and apply ``cfg``'s exact bus inertia."""
    model = mujoco.MjModel.from_xml_path(str(path))
    if not cfg.is_physical:
        set_exact_bus_inertia(model, cfg)
    return model


def export_model(cfg: SpacecraftConfig, path: str | Path) -> None:
    """Write ``cfg`` as MJCF (atomically), noting a placeholder bus inertia when there is one."""
    xml = build_spec(cfg).to_xml()
    if not cfg.is_physical:
        bus_I = BusInertia.of(cfg.bus_inertia_B())
        comment = (
            "<!-- The bus <inertial> below is a placeholder: the configured inertia violates the\n"
            "     triangle inequality, which MuJoCo's compiler refuses. testbed.physics.mjcf.load_model_file\n"
            f"     writes the exact principal moments {np.array2string(bus_I.moments, precision=17)}\n"
            "     into model.body_inertia after compiling. "
            + cfg.note.replace("--", "-") + " -->\n"
        )
        head, sep, rest = xml.partition(">\n")
        xml = head + sep + comment + rest
    write_bytes_atomic(path, xml.encode())


def spin_axes_from_model(model: mujoco.MjModel) -> np.ndarray:
    """Compiled (normalised) spin axes (3, n) in the bus frame, read back from the model."""
    n = model.nu
    G = np.empty((3, n))
    for i in range(n):
        body = model.body(wheel_name(i))
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, body.quat)
        jnt = model.joint(f"{wheel_name(i)}_hinge")
        G[:, i] = R.reshape(3, 3) @ jnt.axis
    return G


def locked_inertia(model: mujoco.MjModel) -> np.ndarray:
    """Rotational block of the free joint's mass matrix: locked inertia about the bus origin, bus frame."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    return M[3:6, 3:6].copy()
