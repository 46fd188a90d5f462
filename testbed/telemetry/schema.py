"""The telemetry schema: its columns, its header, and the checks every log must pass.

One row per sample (docs/telemetry.md): time, the measured bus rate and wheel rates, the
measured attitude where there is one, the commanded relative wheel accelerations where
known, and a lost-sample flag. The header holds the flight model (J_B, I_w), the prior of the
axes (theta0, P0), the sensor noise and the total momentum where known. Everything here is
refused with a ValueError of one line that names the file's own keys and columns.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

SCHEMA = "rw-nme-telemetry/1"
MAX_WHEELS = 32

TIME = "t"
OMEGA = ("omega_BN_B_x", "omega_BN_B_y", "omega_BN_B_z")
QUATERNION = ("q_BN_w", "q_BN_x", "q_BN_y", "q_BN_z")
LOST = "lost"


def wheel_columns(n: int) -> list[str]:
    """``nu_1 .. nu_n``: the measured wheel rates relative to the bus [rad/s]."""
    return [f"nu_{i + 1}" for i in range(n)]


def command_columns(n: int) -> list[str]:
    """``nu_dot_cmd_1 .. nu_dot_cmd_n``: the commanded relative wheel accelerations [rad/s^2]."""
    return [f"nu_dot_cmd_{i + 1}" for i in range(n)]


def column_units(n: int) -> dict[str, tuple[str, str]]:
    """Every column of an n-wheel log: its unit and frame (what the Parquet field metadata and the
    CSV sidecar state per column)."""
    units = {TIME: ("s", "")}
    units.update({c: ("rad/s", "B relative to N, in B") for c in OMEGA})
    units.update({c: ("rad/s", "wheel relative to B") for c in wheel_columns(n)})
    units.update({c: ("", "B to N, scalar first") for c in QUATERNION})
    units.update({c: ("rad/s^2", "wheel relative to B, held to the next row") for c in command_columns(n)})
    units[LOST] = ("", "1: the sample was lost")
    return units


@dataclass(frozen=True)
class EstimatorSettings:
    """Optional tuning of the estimators, the header's ``[estimator]`` table.

    Attributes
    ----------
    kind : str or None
        The estimator a log suggests (``testbed identify`` uses it without ``--estimator``).
    R_wheel_model : str
        "paper" (``I_w^2 sigma_wheel^2 I_3`` per axis) or "axes" (with theta0's unit axes).
    gamma : float
        Gradient-law gain [(N m s)^-2 s^-1].
    pH0 : float
        Prior variance per component of H_N for the estimator of the total momentum [(N m s)^2].
    sigma_drive : float
        Drive error per wheel and command for the rate estimators [rad/s^2].
    """

    kind: str | None = None
    R_wheel_model: str = "paper"
    gamma: float = 10.0
    pH0: float = 1.0
    sigma_drive: float = 0.0


@dataclass(frozen=True)
class TelemetryHeader:
    """A log's header (the Parquet key-value metadata or the CSV's sidecar TOML).

    Attributes
    ----------
    n_wheels : int
        Number of wheels n.
    J_B : (3, 3) array
        Locked inertia of bus and wheels, bus frame [kg m^2]: symmetric, positive definite,
        the inertia of a body.
    I_w : (n,) array
        Wheel spin inertia per wheel [kg m^2].
    theta0 : (3n,) array
        Initial estimate of the stacked spin axes ``[a_1; ...; a_n]``, bus frame.
    P0 : (3n, 3n) array
        Its covariance (a number in the file stands for that number times the identity).
    sigma_gyro : (3,) array
        Gyro noise per bus axis [rad/s].
    sigma_wheel : float
        Tachometer noise per wheel [rad/s].
    sigma_attitude : float
        Attitude noise per axis [rad] (0: none or no attitude).
    H_N : (3,) array or None
        Total angular momentum in N [N m s] where known.
    estimator : EstimatorSettings
        The ``[estimator]`` table.
    source : str
        Where the log came from (free text).
    """

    n_wheels: int
    J_B: np.ndarray
    I_w: np.ndarray
    theta0: np.ndarray
    P0: np.ndarray
    sigma_gyro: np.ndarray
    sigma_wheel: float
    sigma_attitude: float = 0.0
    H_N: np.ndarray | None = None
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)
    source: str = ""

    def to_document(self) -> dict:
        """The header as the file holds it (plain numbers and lists, keys as documented)."""
        P0 = self.P0
        p0 = float(P0[0, 0]) if np.array_equal(P0, P0[0, 0] * np.eye(P0.shape[0])) else None
        doc = {"schema": SCHEMA, "n_wheels": self.n_wheels, "J_B": self.J_B.tolist(), "I_w": self.I_w.tolist(),
               "theta0": self.theta0.reshape(-1, 3).tolist(), "P0": p0 if p0 is not None else P0.tolist(),
               "sigma_gyro": self.sigma_gyro.tolist(), "sigma_wheel": self.sigma_wheel,
               "sigma_attitude": self.sigma_attitude}
        if self.H_N is not None:
            doc["H_N"] = self.H_N.tolist()
        est = self.estimator
        doc["estimator"] = {k: v for k, v in vars(est).items() if v is not None}
        if self.source:
            doc["source"] = self.source
        return doc


HEADER_KEYS = ("schema", "n_wheels", "J_B", "I_w", "theta0", "P0", "sigma_gyro", "sigma_wheel", "sigma_attitude",
               "H_N", "estimator", "source")
REQUIRED_KEYS = ("schema", "n_wheels", "J_B", "I_w", "theta0", "P0", "sigma_gyro", "sigma_wheel")


def _array(doc: dict, key: str, shape: tuple, where: str, what: str) -> np.ndarray:
    try:
        value = np.array(doc[key], dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: {key} must be {what}, got {doc[key]!r}"[:300]) from None
    if value.shape != shape or not np.isfinite(value).all():
        raise ValueError(f"{where}: {key} must be {what} of finite numbers, got {doc[key]!r}"[:300])
    return value


def _number(doc: dict, key: str, where: str, unit: str, default=None, positive: bool = False) -> float:
    value = doc.get(key, default)
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < 0 or (positive and value == 0):
        rule = "> 0" if positive else ">= 0"
        raise ValueError(f"{where}: {key} must be a finite number {rule} [{unit}], got {value!r}")
    return float(value)


def physical_inertia(J_B: np.ndarray, where: str, key: str = "J_B") -> np.ndarray:
    """``J_B`` if it is an inertia (symmetric, positive definite), else ValueError naming ``key``.

    The triangle inequality of the principal moments is not required: the paper's
    ``J = diag(10, 20, 60)`` breaks it, and its runs must export and identify.
    """
    if np.abs(J_B - J_B.T).max() > 1e-9 * np.abs(J_B).max():
        raise ValueError(f"{where}: {key} is not symmetric, so not an inertia [kg m^2]: {J_B.tolist()}")
    moments = np.linalg.eigvalsh(0.5 * (J_B + J_B.T))
    if moments[0] <= 0:
        raise ValueError(f"{where}: {key} is not positive definite (principal moments "
                         f"{', '.join(f'{m:g}' for m in moments)} kg m^2): not the inertia of a body")
    return J_B


def parse_header(doc: dict, where: str) -> TelemetryHeader:
    """Validate a header read from a file (``where`` names it in messages) into a :class:`TelemetryHeader`."""
    if not isinstance(doc, dict):
        raise ValueError(f"{where}: the header is not a table of keys")
    unknown = sorted(set(doc) - set(HEADER_KEYS))
    if unknown:
        raise ValueError(f"{where}: unknown header key {unknown[0]!r}; the keys are {', '.join(HEADER_KEYS)}")
    missing = [k for k in REQUIRED_KEYS if k not in doc]
    if missing:
        raise ValueError(f"{where}: the header has no {missing[0]} (docs/telemetry.md lists the keys)")
    if doc["schema"] != SCHEMA:
        raise ValueError(f"{where}: schema is {doc['schema']!r}; this testbed reads {SCHEMA!r}")
    n = doc["n_wheels"]
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_WHEELS:
        raise ValueError(f"{where}: n_wheels must be a whole number from 1 to {MAX_WHEELS}, got {n!r}")
    J_B = physical_inertia(_array(doc, "J_B", (3, 3), where, "a 3 x 3 inertia [kg m^2]"), where)
    I_w = _array(doc, "I_w", (n,), where, f"{n} spin inertias [kg m^2], one per wheel")
    if (I_w <= 0).any():
        raise ValueError(f"{where}: I_w must be > 0 [kg m^2] for every wheel, got {doc['I_w']!r}")
    theta0 = _array(doc, "theta0", (n, 3), where, f"{n} rows of 3 (the initial axes, bus frame)").ravel()
    if (np.linalg.norm(theta0.reshape(n, 3), axis=1) == 0).any():
        raise ValueError(f"{where}: theta0 has an axis of zero length")
    m = 3 * n
    if np.ndim(doc["P0"]) == 0:
        P0 = _number(doc, "P0", where, "unit of theta squared", positive=True) * np.eye(m)
    else:
        P0 = _array(doc, "P0", (m, m), where, f"a number or a {m} x {m} covariance")
        if np.abs(P0 - P0.T).max() > 1e-10 * np.abs(P0).max() or np.linalg.eigvalsh(0.5 * (P0 + P0.T))[0] <= 0:
            raise ValueError(f"{where}: P0 must be symmetric positive definite")
    sigma_gyro = doc["sigma_gyro"]
    sigma_gyro = np.full(3, _number(doc, "sigma_gyro", where, "rad/s")) if np.ndim(sigma_gyro) == 0 else \
        _array(doc, "sigma_gyro", (3,), where, "a number or 3 numbers [rad/s]")
    if (sigma_gyro < 0).any():
        raise ValueError(f"{where}: sigma_gyro must be >= 0 [rad/s], got {doc['sigma_gyro']!r}")
    H_N = _array(doc, "H_N", (3,), where, "3 numbers [N m s]") if "H_N" in doc else None
    source = doc.get("source", "")
    if not isinstance(source, str):
        raise ValueError(f"{where}: source must be text, got {source!r}"[:300])
    return TelemetryHeader(n_wheels=n, J_B=J_B, I_w=I_w, theta0=theta0, P0=P0, sigma_gyro=sigma_gyro,
                           sigma_wheel=_number(doc, "sigma_wheel", where, "rad/s", positive=True),
                           sigma_attitude=_number(doc, "sigma_attitude", where, "rad", default=0.0), H_N=H_N,
                           estimator=_estimator_settings(doc.get("estimator", {}), where), source=source)


def _estimator_settings(doc, where: str) -> EstimatorSettings:
    if not isinstance(doc, dict):
        raise ValueError(f"{where}: estimator must be a table, got {doc!r}"[:300])
    keys = tuple(vars(EstimatorSettings()))
    unknown = sorted(set(doc) - set(keys))
    if unknown:
        raise ValueError(f"{where}: unknown key estimator.{unknown[0]}; the keys are {', '.join(keys)}")
    kind = doc.get("kind")
    if kind is not None and not isinstance(kind, str):
        raise ValueError(f"{where}: estimator.kind must be a name, got {kind!r}")
    model = doc.get("R_wheel_model", "paper")
    if model not in ("paper", "axes"):
        raise ValueError(f"{where}: estimator.R_wheel_model must be 'paper' or 'axes', got {model!r}")
    return EstimatorSettings(kind=kind, R_wheel_model=model,
                             gamma=_number(doc, "gamma", f"{where} [estimator]", "(N m s)^-2 s^-1", 10.0, True),
                             pH0=_number(doc, "pH0", f"{where} [estimator]", "(N m s)^2", 1.0, True),
                             sigma_drive=_number(doc, "sigma_drive", f"{where} [estimator]", "rad/s^2", 0.0))


_WHEEL = re.compile(r"^(nu|nu_dot_cmd)_([0-9]+)$")


@dataclass(frozen=True)
class Layout:
    """Which optional columns a log has."""

    has_attitude: bool
    has_commands: bool
    has_lost: bool

    def columns(self, n: int) -> list[str]:
        """Every column of the log, in the schema's order."""
        return [TIME, *OMEGA, *wheel_columns(n), *(QUATERNION if self.has_attitude else ()),
                *(command_columns(n) if self.has_commands else ()), *((LOST,) if self.has_lost else ())]


def check_columns(names: list[str], n: int, where: str) -> Layout:
    """The layout of a log whose columns are ``names`` for a header of ``n`` wheels; ValueError
    for a missing, unknown or repeated column, or wheel columns that do not match ``n``."""
    if len(set(names)) != len(names):
        repeated = next(c for c in names if names.count(c) > 1)
        raise ValueError(f"{where}: column {repeated!r} appears twice")
    for kind in ("nu", "nu_dot_cmd"):
        numbers = sorted(int(m.group(2)) for c in names if (m := _WHEEL.match(c)) and m.group(1) == kind)
        if numbers and numbers[-1] > n:
            raise ValueError(f"{where}: the header says n_wheels = {n}, but the log has a column {kind}_{numbers[-1]}"
                             f" ({len(numbers)} {kind} columns)")
    layout = Layout(has_attitude=any(c in names for c in QUATERNION), has_commands=any(c in names for c in
                    command_columns(n)), has_lost=LOST in names)
    expected = layout.columns(n)
    unknown = [c for c in names if c not in expected]
    if unknown:
        raise ValueError(f"{where}: unknown column {unknown[0]!r} ({len(names)} columns; an {n}-wheel log has at most "
                         f"{len(Layout(True, True, True).columns(n))}: docs/telemetry.md)")
    missing = [c for c in expected if c not in names]
    if missing:
        raise ValueError(f"{where}: missing column {missing[0]!r}")
    return layout
