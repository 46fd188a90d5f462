"""Spacecraft configuration: locked inertia, wheel axes and wheel properties, and presets.

All quantities are SI and resolved in the bus frame B; positions are relative to the system
centre of mass. ``J_B`` is the *locked* (composite) inertia of bus plus wheels about that
point, the ``J`` of the paper's eq. (1). A spacecraft read from an MJCF file
(:mod:`testbed.config.mjcf`) carries the file's path in ``mjcf``: its MuJoCo truth is
compiled from that file, and the numbers here are what was read from it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from testbed.config.validation import (MAX_NAME_CHARS, MAX_WHEELS, MIN_WHEELS, RANGES, file_key, number_text,
                                       require_bool, require_in_range, require_limit, require_matrix,
                                       require_per_wheel, require_rows, require_text)
from testbed.geometry import (axes_from_rows, check_wheel_set, inertia_problem, principal_moments, triangle_problem,
                              unit_axes)


@dataclass(frozen=True)
class SpacecraftConfig:
    """A free-floating bus with 4 <= n <= 8 reaction wheels.

    Every numeric field has a valid range (:data:`testbed.config.validation.RANGES`);
    messages name the scenario-file keys (``[wheels] axes`` for ``spin_axes_B``).

    Parameters
    ----------
    name : str
        Label carried into recordings and summaries.
    J_B : (3, 3) nested tuple [kg m^2]
        Locked inertia of bus plus wheels about the system centre of mass (eq. 1).
    spin_axes_B : (n, 3) nested tuple
        True wheel spin axes (the paper's theta); normalised on use.
    I_w : float or (n,) tuple [kg m^2]
        Wheel inertia about its spin axis (the paper's I_w), one for every wheel or one per wheel.
    I_transverse : float or (n,) tuple [kg m^2]
        Wheel inertia about any axis through its centre normal to the spin axis; a rigid
        axisymmetric wheel has ``I_transverse >= I_w / 2``.
    wheel_mass : float or (n,) tuple [kg]
    wheel_positions_B : (n, 3) nested tuple [m] or None
        Wheel centres relative to the system centre of mass; None puts them all there.
    bus_mass : float [kg]
        Everything but the wheels (bus and the appendages fixed to it).
    max_wheel_torque : float [N m]
        Motor torque limit per wheel (inf: none, the paper's assumption).
    max_wheel_speed : float [rad/s]
        Wheel speed limit relative to the bus (inf: none).
    wheel_coulomb_friction : float [N m]
        Dry friction torque on each hinge (MuJoCo ``frictionloss``); 0 in the paper.
    wheel_viscous_friction : float [N m s/rad]
        Viscous friction on each hinge (MuJoCo ``damping``); 0 in the paper.
    allow_nonphysical_inertia : bool
        Accept a ``J_B`` (or a bus remainder) whose principal moments violate A + B >= C.
        No rigid body has such an inertia; the paper's does (see ``note``).
    mjcf : str or None
        Absolute path of the MJCF file the spacecraft was read from (the MuJoCo truth is
        compiled from it), or None: the truth is built from these numbers.
    note : str
        Where the numbers come from and anything unusual about them.
    """

    name: str
    J_B: tuple
    spin_axes_B: tuple
    I_w: float = 0.001
    I_transverse: float = 0.0006
    wheel_mass: float = 1.0
    wheel_positions_B: tuple | None = None
    bus_mass: float = 100.0
    max_wheel_torque: float = float("inf")
    max_wheel_speed: float = float("inf")
    wheel_coulomb_friction: float = 0.0
    wheel_viscous_friction: float = 0.0
    allow_nonphysical_inertia: bool = False
    mjcf: str | None = None
    note: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        require_text(self.name, "spacecraft.name", MAX_NAME_CHARS)
        require_text(self.note, "spacecraft.note")
        J = require_matrix(self.J_B, (3, 3), "spacecraft.J_B")
        axes = require_rows(self.spin_axes_B, "spacecraft.spin_axes_B")
        n = axes.shape[0]
        if not MIN_WHEELS <= n <= MAX_WHEELS:
            raise ValueError(f"{file_key('spacecraft.spin_axes_B')} lists {n} wheels; null motion needs at least "
                             f"{MIN_WHEELS}, and at most {MAX_WHEELS} are supported")
        try:
            check_wheel_set(unit_axes(axes_from_rows(axes)))
        except ValueError as e:
            raise ValueError(f"{file_key('spacecraft.spin_axes_B')}: {e}") from None
        for name in ("I_w", "I_transverse", "wheel_mass"):
            require_per_wheel(getattr(self, name), f"spacecraft.{name}", n)
        for name in ("bus_mass", "wheel_coulomb_friction", "wheel_viscous_friction"):
            require_in_range(getattr(self, name), f"spacecraft.{name}")
        for name in ("max_wheel_torque", "max_wheel_speed"):
            require_limit(getattr(self, name), f"spacecraft.{name}")
        if self.wheel_coulomb_friction >= self.max_wheel_torque:
            raise ValueError(f"{file_key('spacecraft.wheel_coulomb_friction')} = {self.wheel_coulomb_friction} N m "
                             f"must be below {file_key('spacecraft.max_wheel_torque')} = {self.max_wheel_torque} N m, "
                             "or the wheels can never turn")
        thin = np.flatnonzero(self.I_transverse_array < 0.5 * self.I_w_array)
        if thin.size:
            i = int(thin[0])
            raise ValueError(
                f"wheel {i + 1}: {file_key('spacecraft.I_transverse')} = {self.I_transverse_array[i]} < "
                f"{file_key('spacecraft.I_w')} / 2 = {0.5 * self.I_w_array[i]}: no rigid axisymmetric wheel has that; "
                "raise I_transverse"
            )
        if self.wheel_positions_B is not None:
            require_rows(self.wheel_positions_B, "spacecraft.wheel_positions_B", n)
        if self.mjcf is not None and not isinstance(self.mjcf, str):
            raise ValueError(f"{file_key('spacecraft.mjcf')} must be a path (a string) or None, got {self.mjcf!r}")
        require_bool(self.allow_nonphysical_inertia, "spacecraft.allow_nonphysical_inertia")
        J_key = file_key("spacecraft.J_B")
        low, high, _ = RANGES["spacecraft.J_B"]
        if np.abs(J).max() > high:  # beyond the range, before any arithmetic on it can overflow
            raise ValueError(f"{J_key}: entries must be at most {number_text(high)} kg m^2 in magnitude, "
                             f"got {np.abs(J).max():.3g}")
        why = inertia_problem(J)
        if why is None:
            moments = principal_moments(J)
            if moments[0] < low or moments[-1] > high:
                why = (f"principal moments {', '.join(f'{m:.6g}' for m in moments)} must be in "
                       f"[{number_text(low)}, {number_text(high)}] kg m^2")
        if why is not None:
            raise ValueError(f"{J_key}: {why}")
        for label, M in ((J_key, J), (f"the bus ({J_key} minus the wheels)", self.bus_inertia_B())):
            why = inertia_problem(M)
            if why is not None:
                raise ValueError(f"{label}: {why}; no physical body has this inertia")
            why = triangle_problem(M)
            if why is not None and not self.allow_nonphysical_inertia:
                raise ValueError(
                    f"{label}: {why}; no physical body has this inertia "
                    f"(set {file_key('spacecraft.allow_nonphysical_inertia')} = true to simulate it anyway)"
                )

    # Derived arrays ------------------------------------------------------------------
    @property
    def n_wheels(self) -> int:
        return len(self.spin_axes_B)

    @property
    def J_B_array(self) -> np.ndarray:
        """Locked inertia (3, 3) [kg m^2]."""
        return np.array(self.J_B, dtype=float)

    @property
    def G_B(self) -> np.ndarray:
        """Unit spin axes as columns (3, n): the true theta reshaped."""
        return unit_axes(axes_from_rows(self.spin_axes_B))

    @property
    def I_w_array(self) -> np.ndarray:
        """Spin inertia of each wheel (n,) [kg m^2]."""
        return np.broadcast_to(np.array(self.I_w, dtype=float), (self.n_wheels,)).copy()

    @property
    def I_transverse_array(self) -> np.ndarray:
        """Transverse inertia of each wheel (n,) [kg m^2]."""
        return np.broadcast_to(np.array(self.I_transverse, dtype=float), (self.n_wheels,)).copy()

    @property
    def wheel_mass_array(self) -> np.ndarray:
        """Mass of each wheel (n,) [kg]."""
        return np.broadcast_to(np.array(self.wheel_mass, dtype=float), (self.n_wheels,)).copy()

    @property
    def positions_B(self) -> np.ndarray:
        """Wheel centres (n, 3) [m]."""
        if self.wheel_positions_B is None:
            return np.zeros((self.n_wheels, 3))
        return np.array(self.wheel_positions_B, dtype=float)

    @property
    def is_physical(self) -> bool:
        """True when both J_B and the bus remainder satisfy the triangle inequality."""
        return triangle_problem(self.J_B_array) is None and triangle_problem(self.bus_inertia_B()) is None

    def wheel_inertia_B(self, i: int) -> np.ndarray:
        """Inertia (3, 3) of wheel i about its own centre, in the bus frame."""
        a = self.G_B[:, i]
        I_s, I_t = self.I_w_array[i], self.I_transverse_array[i]
        return I_t * np.eye(3) + (I_s - I_t) * np.outer(a, a)

    def bus_com_B(self) -> np.ndarray:
        """Bus centre of mass (3,) that puts the system centre of mass at the origin."""
        if np.ndim(self.wheel_mass) == 0:
            return -self.wheel_mass * self.positions_B.sum(axis=0) / self.bus_mass
        return -(self.wheel_mass_array @ self.positions_B) / self.bus_mass

    def bus_inertia_B(self) -> np.ndarray:
        """Bus inertia (3, 3) about its own centre of mass such that the locked total is J_B."""
        def shift(m: float, r: np.ndarray) -> np.ndarray:  # parallel-axis term
            return m * (r @ r * np.eye(3) - np.outer(r, r))

        J = self.J_B_array.copy()
        for i, (m, r) in enumerate(zip(self.wheel_mass_array, self.positions_B)):
            J -= self.wheel_inertia_B(i) + shift(m, r)
        return J - shift(self.bus_mass, self.bus_com_B())


PAPER_AXES = (
    (0.7037, 0.0693, 0.7071),
    (0.0693, 0.7037, 0.7071),
    (0.9952, 0.0980, 0.0),
    (0.0, -0.7071, 0.7071),
)
PAPER_AXES_ESTIMATE_0 = (
    (0.7121, 0.0928, 0.6959),
    (0.0928, 0.7121, 0.6959),
    (0.6845, 0.7290, 0.0),
    (0.9916, 0.1292, 0.0),
)

PAPER = SpacecraftConfig(
    name="paper",
    J_B=((10.0, 0.0, 0.0), (0.0, 20.0, 0.0), (0.0, 0.0, 60.0)),
    spin_axes_B=PAPER_AXES,
    wheel_positions_B=tuple(tuple(0.3 * np.array(a) / np.linalg.norm(a)) for a in PAPER_AXES),
    allow_nonphysical_inertia=True,
    note=(
        "Weiss, Leve, Kolmanovsky, Jah (2015), Section 4. J = diag(10, 20, 60) kg m^2 violates "
        "the triangle inequality (10 + 20 < 60): no rigid body has it. It is simulated exactly "
        "anyway, by writing the bus inertia into the compiled MuJoCo model."
    ),
)

# A physically realisable bus of the same size class: principal moments 30, 40, 60 satisfy
# A + B >= C with margin, and the wheels sit 0.3 m from the centre of mass.
REALIZABLE = SpacecraftConfig(
    name="realizable",
    J_B=((30.0, 0.0, 0.0), (0.0, 40.0, 0.0), (0.0, 0.0, 60.0)),
    spin_axes_B=PAPER_AXES,
    wheel_positions_B=PAPER.wheel_positions_B,
    note="Paper's wheel axes on a bus whose inertia diag(30, 40, 60) kg m^2 a rigid body can have.",
)

PRESETS = {c.name: c for c in (PAPER, REALIZABLE)}
