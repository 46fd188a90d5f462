"""The validators every configuration uses: one rule, one message, ``(value, name, ...)`` order.

Each raises ValueError naming the field, the value and the rule; the scenario-file layer adds
the file and table.
"""

from __future__ import annotations

import numpy as np


def _is_real(value) -> bool:
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, (int, float, np.integer, np.floating))


def require_number(value, name: str, positive: bool = True) -> float:
    """A finite real number, > 0 unless ``positive`` is False."""
    if not _is_real(value) or not np.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return float(value)


def require_nonnegative(value, name: str) -> float:
    """A finite real number >= 0."""
    if not _is_real(value) or not np.isfinite(value) or value < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return float(value)


def require_limit(value, name: str) -> float:
    """A positive number or inf (no limit)."""
    if not _is_real(value) or np.isnan(value) or value <= 0:
        raise ValueError(f"{name} must be a positive number or inf (no limit), got {value!r}")
    return float(value)


def require_integer(value, name: str, minimum: int) -> int:
    """An integer >= ``minimum`` (booleans refused)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def require_choice(value, name: str, options: tuple[str, ...]) -> str:
    """One of ``options``."""
    if not isinstance(value, str) or value not in options:
        raise ValueError(f"{name} must be one of {', '.join(options)}; got {value!r}")
    return value


def is_numeric(value) -> bool:
    """Whether ``value`` converts to a float array."""
    try:
        np.array(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


def require_matrix(value, shape: tuple[int, ...], name: str) -> np.ndarray:
    """A finite float array of ``shape``."""
    if not is_numeric(value):
        raise ValueError(f"{name} must be numeric, got {value!r}")
    a = np.array(value, dtype=float)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf: {value!r}")
    return a


def require_per_wheel(value, name: str, n: int) -> np.ndarray:
    """A number > 0 for every wheel or a list of n numbers > 0, as an (n,) float array."""
    if _is_real(value):
        return np.full(n, require_number(value, name))
    if not is_numeric(value) or np.ndim(value) != 1:
        raise ValueError(f"{name} must be a number or a list of {n} numbers (one per wheel), got {value!r}")
    a = np.array(value, dtype=float)
    if a.size != n:
        raise ValueError(f"{name} has {a.size} values for {n} wheels")
    for i, x in enumerate(a):
        require_number(float(x), f"{name}[{i}]")
    return a
