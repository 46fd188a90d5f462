"""The MuJoCo plant's per-stage callback in C (``testbed/physics/_stage_kernel.c``), where built.

A run whose drive acts at every RK4 stage (in orbit, or with a non-zero total momentum: see
:mod:`testbed.physics.mujoco_plant`) calls the environment's torque and the drive's law four
times a physics step. As Python callbacks those calls cost about 35 us a stage, several times
the integrator step itself; the compiled callback is handed to MuJoCo as a C function pointer
(MuJoCo's bindings take a ctypes function pointer for ``mjcb_control``) and costs no Python
call. Its arithmetic is the Python callbacks' operation for operation, so the two give the
same bits (``tests/testbed/physics/test_stage_kernel.py``).

Where the kernel could not be built (no C compiler or Python headers at install time), or the
MuJoCo library's functions cannot be found, the plant runs the Python callbacks, with a
warning on first use. ``TESTBED_STAGE_KERNEL=python`` forces them, ``TESTBED_STAGE_KERNEL=c``
insists on the kernel.
"""

from __future__ import annotations

import ctypes
import glob
import itertools
import os
import warnings

import mujoco
import numpy as np

#: The environment variable that chooses the stage callback: "c" or "python" (unset: C where built).
KERNEL_ENV = "TESTBED_STAGE_KERNEL"
MAX_WHEELS = 32  # the kernel's fixed arrays (_stage_kernel.c)
_LIBRARIES = ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll")  # the mujoco package's own library

_tokens = itertools.count(1)


class StageKernel:
    """The compiled callback and the MuJoCo functions it calls."""

    def __init__(self, module, solve_m: int, get_state: int):
        self.module, self.solve_m, self.get_state = module, solve_m, get_state
        self.time_sig = int(mujoco.mjtState.mjSTATE_TIME)
        #: What ``mujoco.set_mjcb_control`` is given: a ctypes function pointer to the C callback.
        self.callback = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(module.callback_address())


def _mujoco_functions() -> tuple[int, int]:
    """The addresses of ``mj_solveM`` and ``mj_getState`` in the library the mujoco package loaded."""
    here = os.path.dirname(mujoco.__file__)
    paths = [p for pattern in _LIBRARIES for p in sorted(glob.glob(os.path.join(here, pattern)))]
    if not paths:
        raise OSError(f"no MuJoCo library beside {mujoco.__file__}")
    lib = ctypes.CDLL(paths[0])  # already loaded by the mujoco package: the same library
    return (ctypes.cast(lib.mj_solveM, ctypes.c_void_p).value, ctypes.cast(lib.mj_getState, ctypes.c_void_p).value)


def _load() -> StageKernel | str:
    """The kernel :data:`KERNEL_ENV` asks for, or why the Python callbacks run instead."""
    choice = os.environ.get(KERNEL_ENV, "")
    if choice not in ("", "c", "python"):
        raise ImportError(f"{KERNEL_ENV} must be 'c' or 'python' (or unset), got {choice!r}")
    if choice == "python":
        return f"{KERNEL_ENV}=python"
    try:
        from testbed.physics import _stage_kernel
    except ImportError:
        reason = "the stage kernel testbed/physics/_stage_kernel.c is not compiled"
    else:
        try:
            return StageKernel(_stage_kernel, *_mujoco_functions())
        except (OSError, AttributeError) as e:
            reason = f"the stage kernel cannot reach MuJoCo's functions ({e})"
    if choice == "c":
        raise ImportError(f"{KERNEL_ENV}=c but {reason}: run `pip install -e .` in the project root (it needs a C "
                          "compiler and the Python headers)")
    return reason


_kernel = _load()
_warned = False


def kernel() -> StageKernel | None:
    """The compiled stage callback, or None (the Python callbacks), warning once why."""
    global _warned
    if isinstance(_kernel, StageKernel):
        return _kernel
    if not _warned and not _kernel.startswith(KERNEL_ENV):
        _warned = True
        warnings.warn(f"{_kernel}: the MuJoCo plant's per-stage drive runs in Python, several times slower per "
                      "step in orbit; `pip install -e .` with a C compiler builds it", RuntimeWarning, stacklevel=3)
    return None


class StageBinding:
    """One plant's constants for the kernel (:meth:`command` binds them again after another
    plant used the kernel): its MjData's arrays, wheel dofs and actuators, the drive's gains
    ``W_ctrl`` (controls per wheel acceleration), its physics step ``dt`` [s], and the environment
    (None: the vacuum; else its :meth:`~testbed.physics.environment.Environment.stage_constants`)."""

    def __init__(self, k: StageKernel, data: mujoco.MjData, quat: int, omega: int, dofs, acts, W_ctrl: np.ndarray,
                 dt: float, environment):
        self.kernel, self.token, self.environment = k, next(_tokens), environment
        scratch = np.zeros(2 * data.qvel.size)  # f and M^-1 f of a stage: the kernel writes it
        if environment is None:
            constants = (False, np.zeros(8), np.zeros(9), np.zeros(3), np.zeros(3), False, 0.0, 1.0)
        else:
            constants = (True, *environment.stage_constants())
        has_env, orbit_c, J, tau_N, tau_B, has_orbit, walk, knot_s = constants
        # What bind() is given, kept for binding again: the kernel copies the constants and keeps
        # pointers to MjData's arrays and to the scratch, which this tuple keeps alive.
        self._bind = (self.token, data._address, k.solve_m, k.get_state, k.time_sig, data.qpos, data.qvel,
                      data.qfrc_passive, data.qfrc_bias, data.ctrl, scratch, int(quat), int(omega),
                      np.ascontiguousarray(dofs, dtype=np.int64), np.ascontiguousarray(acts, dtype=np.int64),
                      np.ascontiguousarray(W_ctrl, dtype=float), float(dt), has_env, orbit_c, J, tau_N, tau_B,
                      has_orbit, float(walk), float(knot_s))

    def command(self, t0: float, u: np.ndarray, nu_ref: np.ndarray, t_end: float) -> None:
        """Hand the kernel one command: start time ``t0`` [s], commanded accelerations ``u``, the
        rate reference at ``t0``, the walk's knots through ``t_end``."""
        knots = None if self.environment is None else self.environment.walk_knots_through(t_end)
        m = self.kernel.module
        if not m.command(self.token, t0, u, nu_ref, knots):
            m.bind(*self._bind)
            m.command(self.token, t0, u, nu_ref, knots)

    def check(self) -> None:
        """Raise where a stage of the last command found another MjData or ran past the walk's knots."""
        error = self.kernel.module.take_error()
        if error:
            raise RuntimeError("the compiled stage callback was called for another MuJoCo model while this plant "
                               "stepped (MuJoCo's callbacks are global: step one plant at a time per process)"
                               if error == 1 else "the compiled stage callback ran past the walk's drawn knots")
