"""The orbit and the environment torques of a run: ``[orbit]`` and ``[environment]`` of a scenario file.

Without either (``Scenario.orbit`` and ``Scenario.environment`` None) a run is in the paper's
vacuum: no external torque, a constant total momentum. Conventions are Basilisk's
(:mod:`estimators.gravity_gradient`): a circular orbit about a point-mass Earth, N the
Earth-centred inertial frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimators.gravity_gradient import R_EARTH, CircularOrbit
from testbed.config.validation import RANGES, file_key, number_text, require_bool, require_in_range, require_vector


@dataclass(frozen=True)
class OrbitConfig:
    """A circular orbit: ``r_N = R3(-raan) R1(-inclination) [cos u, sin u, 0] (R_E + altitude)``,
    ``u = arg_latitude0 + n t``, ``n = sqrt(mu / r^3)``.

    altitude_km [km] above the Earth's equatorial radius R_E = 6378.1366 km;
    inclination_deg, raan_deg, arg_latitude0_deg [deg] (the argument of latitude at t = 0).
    """

    altitude_km: float = 500.0
    inclination_deg: float = 97.4
    raan_deg: float = 0.0
    arg_latitude0_deg: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.altitude_km, (int, float)) and not isinstance(self.altitude_km, bool) \
                and np.isfinite(self.altitude_km) and self.altitude_km <= 0:
            low, high, _ = RANGES["orbit.altitude_km"]
            raise ValueError(f"{file_key('orbit.altitude_km')} must be a height above the Earth's surface in "
                             f"[{number_text(low)}, {number_text(high)}] km; {self.altitude_km:g} puts the orbit "
                             f"inside the Earth (radius {R_EARTH / 1e3:g} km)")
        for name in ("altitude_km", "inclination_deg", "raan_deg", "arg_latitude0_deg"):
            require_in_range(getattr(self, name), f"orbit.{name}")

    @property
    def circular_orbit(self) -> CircularOrbit:
        """The orbit in SI units, as the physics and the estimator take it."""
        return CircularOrbit(R_EARTH + 1e3 * self.altitude_km, np.radians(self.inclination_deg),
                             np.radians(self.raan_deg), np.radians(self.arg_latitude0_deg))


@dataclass(frozen=True)
class EnvironmentConfig:
    """The external torques on the bus.

    gravity_gradient : the torque ``3 mu / r^5 r_B x J r_B`` of the ``[orbit]``, J the truth's
        locked inertia (MuJoCo's, for an MJCF spacecraft)
    residual_torque_N : (3,) [N m] constant torque in N (an aerodynamic, radiation-pressure or
        magnetic proxy)
    residual_torque_B : (3,) [N m] constant torque in B
    residual_torque_walk : [N m / sqrt(s)] random walk of a torque in B, starting at 0 (seeded by
        the run's seed; the same walk in every engine)
    """

    gravity_gradient: bool = True
    residual_torque_N: tuple = (0.0, 0.0, 0.0)
    residual_torque_B: tuple = (0.0, 0.0, 0.0)
    residual_torque_walk: float = 0.0

    def __post_init__(self) -> None:
        require_bool(self.gravity_gradient, "environment.gravity_gradient")
        for name in ("residual_torque_N", "residual_torque_B"):
            object.__setattr__(self, name, tuple(float(x) for x in require_vector(getattr(self, name),
                                                                                  f"environment.{name}", 3)))
        require_in_range(self.residual_torque_walk, "environment.residual_torque_walk")

    @property
    def has_residual(self) -> bool:
        """Whether any residual torque (constant or walk) acts."""
        return bool(np.any(self.residual_torque_N) or np.any(self.residual_torque_B) or self.residual_torque_walk > 0)


def check_orbit_environment(orbit: OrbitConfig | None, environment: EnvironmentConfig | None) -> None:
    """The rules between ``[orbit]`` and ``[environment]``: the gravity gradient needs an orbit, and an
    orbit enters a run only through the gravity gradient. ValueError naming the keys."""
    if orbit is not None and (environment is None or not environment.gravity_gradient):
        raise ValueError(f"[orbit] is given but {file_key('environment.gravity_gradient')} is false (or there is no "
                         "[environment]): the orbit enters a run only through the gravity gradient; set "
                         f"{file_key('environment.gravity_gradient')} = true, or drop [orbit]")
    if environment is not None and environment.gravity_gradient and orbit is None:
        raise ValueError(f"{file_key('environment.gravity_gradient')} = true needs an [orbit] (altitude_km, "
                         "inclination_deg, raan_deg, arg_latitude0_deg); add one, or set it to false")
