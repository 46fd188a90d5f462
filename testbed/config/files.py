"""Scenario files: TOML that starts from a registered scenario and overrides its fields.

Example (``examples/my_scenario.toml``)::

    base = "paper-case3"
    name = "case3-long-horizon"
    duration = 2000
    seed = 4

    [planner]
    horizon = 20

Top-level keys: ``base`` (required), ``name``, ``description``, ``duration``, ``seed``,
``control_dt``, ``physics_dt``, ``omega0_BN_B``, ``nu0``, ``plant``. Tables:
``[spacecraft]``, ``[wheels]``, ``[sensors]``, ``[estimator]``, ``[planner]``, ``[model]``,
``[orbit]``, ``[environment]`` (:mod:`testbed.config.environment`; without them, the vacuum);
``[control]``, ``[reference]`` (:mod:`testbed.config.control`);
their keys are the fields of the matching configuration dataclasses. ``[wheels]`` holds
``axes`` and ``positions`` (spin axes and wheel centres; new axes without positions put the
wheels at the centre of mass),
``max_torque`` [N m], ``max_speed`` [rad/s], ``coulomb_friction`` [N m] and
``viscous_friction`` [N m s/rad]. Every value is validated by the dataclass it lands in,
against its range (:data:`testbed.config.validation.RANGES`); errors name the file and the
key as the file spells it; unknown keys are refused with the nearest valid name. A UTF-8
byte-order mark is accepted.

``[spacecraft] mjcf = "PATH.xml"`` (relative to the scenario file) makes that MJCF the truth
(:mod:`testbed.config.mjcf`); the spacecraft is then what the file says, so no other
``[spacecraft]`` key goes with it and ``[wheels]`` takes only ``max_speed`` (MJCF has no speed
limit). ``[model]`` (:class:`~testbed.config.scenario.ModelConfig`) sets what the estimator and
the planner believe where it differs from the truth.
"""

from __future__ import annotations

import dataclasses
import difflib
import re
import tomllib
from pathlib import Path

from testbed.config.environment import EnvironmentConfig, OrbitConfig
from testbed.config.control import ControlConfig, ReferenceConfig
from testbed.config.registry import get_scenario
from testbed.config.scenario import EstimatorConfig, ModelConfig, PlannerConfig, Scenario, SensorConfig
from testbed.config.spacecraft import PRESETS, SpacecraftConfig
from testbed.config.validation import MAX_NAME_CHARS, WHEEL_KEYS
from testbed.inputs import regular_file

TOP_LEVEL = ("base", "name", "description", "duration", "seed", "control_dt", "physics_dt", "omega0_BN_B", "nu0",
             "plant")
TABLES = {
    "spacecraft": tuple(f.name for f in dataclasses.fields(SpacecraftConfig)
                        if f.name not in WHEEL_KEYS.values()) + ("preset",),
    "wheels": tuple(WHEEL_KEYS),
    "sensors": tuple(f.name for f in dataclasses.fields(SensorConfig)),
    "estimator": tuple(f.name for f in dataclasses.fields(EstimatorConfig)),
    "planner": tuple(f.name for f in dataclasses.fields(PlannerConfig)),
    "model": tuple(f.name for f in dataclasses.fields(ModelConfig)),
    "orbit": tuple(f.name for f in dataclasses.fields(OrbitConfig)),
    "environment": tuple(f.name for f in dataclasses.fields(EnvironmentConfig)),
    "control": tuple(f.name for f in dataclasses.fields(ControlConfig)),
    "reference": tuple(f.name for f in dataclasses.fields(ReferenceConfig)),
}
#: The optional tables (None in the vacuum) and their dataclasses.
OPTIONAL_TABLES = {"orbit": OrbitConfig, "environment": EnvironmentConfig}


class ScenarioFileError(ValueError):
    """A scenario file that cannot be read or does not validate."""


def check_keys(table: dict, allowed: tuple[str, ...], where: str) -> None:
    for key in table:
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f"; valid keys: {', '.join(allowed)}"
            raise ScenarioFileError(f"{where}: unknown key {key!r}{hint}")


def _table(doc: dict, name: str, path: Path) -> dict:
    value = doc.get(name, {})
    if not isinstance(value, dict):
        raise ScenarioFileError(f"{path}: {name} must be a table ([{name}]), got {value!r}")
    check_keys(value, TABLES[name], f"{path} [{name}]")
    return value


def validated(where: str, build):
    """``build()``, its ValueError (whose message names the key) prefixed with ``where`` (the file)."""
    try:
        return build()
    except ScenarioFileError:
        raise
    except ValueError as e:
        raise ScenarioFileError(f"{where}: {e}") from None


def read_toml(path: Path, what: str) -> dict:
    """The TOML document at ``path``; ``what`` ("scenario", "campaign") names it in errors."""
    try:
        regular_file(path, f"{what} file")  # a FIFO would block, /dev/zero never end
    except (FileNotFoundError, ValueError) as e:
        raise ScenarioFileError(str(e)) from None
    try:
        text = path.read_bytes().decode("utf-8-sig")  # a byte-order mark is valid UTF-8
    except OSError as e:
        raise ScenarioFileError(f"{what} file {str(path)!r} cannot be read: {e.strerror}") from None
    except UnicodeDecodeError:
        raise ScenarioFileError(f"{path}: not a UTF-8 text file") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioFileError(f"{path}: malformed TOML: {e}") from None
    except RecursionError:
        raise ScenarioFileError(f"{path}: malformed TOML: arrays or tables nested too deeply") from None


def is_scenario_file(ref: str) -> bool:
    """Whether ``ref`` names a scenario file (``*.toml``, in any case) rather than a registered scenario."""
    return ref.lower().endswith(".toml")


def default_name(path: Path) -> str:
    """The file's stem as a safe name (:func:`~testbed.config.validation.require_file_stem`), for a
    file without ``name``: anything unsafe replaced by ``_``."""
    stem = re.sub(r'[\\:*?"<>|\x00-\x1f\x7f]', "_", path.stem).replace("..", "_")[:MAX_NAME_CHARS]
    return stem.lstrip(".- ").rstrip(". ") or "scenario"


def scenario_from_toml(path: str | Path) -> Scenario:
    """Read and validate a scenario file; raise :class:`ScenarioFileError` naming the problem."""
    path = Path(path)
    doc = read_toml(path, "scenario")
    check_keys({k: v for k, v in doc.items() if not isinstance(v, dict) or k not in TABLES},
                TOP_LEVEL + tuple(TABLES), str(path))
    if "base" not in doc:
        raise ScenarioFileError(f"{path}: missing 'base' (the registered scenario to start from, e.g. base = \"paper-case3\")")
    base = validated(f"{path}", lambda: get_scenario(doc["base"]))

    sc_table = dict(_table(doc, "spacecraft", path))
    wheels = _table(doc, "wheels", path)
    if "mjcf" in sc_table:
        spacecraft = _spacecraft_from_mjcf(path, sc_table, wheels)
    else:
        preset = sc_table.pop("preset", None)
        if preset is not None and (not isinstance(preset, str) or preset not in PRESETS):
            raise ScenarioFileError(f"{path}: [spacecraft] preset: unknown {preset!r}; choose from {', '.join(PRESETS)}")
        sc_base = PRESETS[preset] if preset else base.spacecraft
        sc_changes = {**sc_table, **{WHEEL_KEYS[k]: v for k, v in wheels.items()}}
        if "axes" in wheels and "positions" not in wheels:
            sc_changes["wheel_positions_B"] = None  # the base's positions belong to its own axes
        spacecraft = validated(str(path), lambda: dataclasses.replace(sc_base, **sc_changes))

    parts = {name: validated(str(path), lambda n=name: dataclasses.replace(getattr(base, n), **_table(doc, n, path)))
             for name in ("sensors", "estimator", "planner", "model", "control", "reference")}
    for name, cls in OPTIONAL_TABLES.items():  # from the base's own where it has one
        if name in doc:
            table, start = _table(doc, name, path), getattr(base, name)
            parts[name] = validated(str(path), lambda t=table, c=cls, b=start: dataclasses.replace(b, **t) if b else c(**t))
    top = {k: doc[k] for k in TOP_LEVEL if k in doc and k != "base"}
    if "name" not in top:
        top["name"] = default_name(path)
    return validated(str(path), lambda: base.replace(spacecraft=spacecraft, **parts, **top))


def _spacecraft_from_mjcf(path: Path, sc_table: dict, wheels: dict) -> SpacecraftConfig:
    """The spacecraft of ``[spacecraft] mjcf`` (relative to the scenario file ``path``)."""
    from testbed.config.mjcf import read_mjcf  # compiles with MuJoCo: only when asked

    mjcf = sc_table.pop("mjcf")
    if sc_table:
        raise ScenarioFileError(f"{path}: [spacecraft] {next(iter(sc_table))}: the spacecraft is read from "
                                f"mjcf = {mjcf!r}; edit the MJCF, or set what the filter believes in [model]")
    other = [k for k in wheels if k != "max_speed"]
    if other:
        raise ScenarioFileError(f"{path}: [wheels] {other[0]}: the wheels are read from [spacecraft] mjcf = {mjcf!r}; "
                                "only max_speed (which MJCF cannot say) may be set here")
    if not isinstance(mjcf, str):
        raise ScenarioFileError(f"{path}: [spacecraft] mjcf must be a path to an MJCF file (a string), got {mjcf!r}")
    spacecraft = validated(f"{path}: [spacecraft] mjcf", lambda: read_mjcf(path.parent / mjcf))
    changes = {WHEEL_KEYS[k]: v for k, v in wheels.items()}
    return validated(str(path), lambda: dataclasses.replace(spacecraft, **changes))
