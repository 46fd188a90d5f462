"""Documented ranges: every numeric field has one, enforced with the limit in the message and
listed in docs/scenarios.md; messages name the file's keys."""

import dataclasses
import re
from pathlib import Path

import pytest

from testbed.campaign.spec import Campaign, Dispersions
from testbed.config import SCENARIOS, EstimatorConfig, ModelConfig, PlannerConfig, SensorConfig
from testbed.config.environment import EnvironmentConfig, OrbitConfig
from testbed.config.control import ControlConfig, ReferenceConfig
from testbed.config.files import ScenarioFileError, scenario_from_toml
from testbed.config.spacecraft import PAPER
from testbed.config.validation import RANGES, WHEEL_KEYS, file_key, number_text
from tests.helpers import toml_value

DOCS = (Path(__file__).resolve().parents[3] / "docs" / "scenarios.md").read_text()


def _numeric(value) -> bool:
    if isinstance(value, bool):
        return False
    if isinstance(value, (int, float)):
        return True
    return isinstance(value, (tuple, list)) and len(value) > 0 and all(_numeric(v) for v in value)


def numeric_fields():
    """Configuration paths of every numeric field, found from instances that set them all."""
    campaign = Campaign("c", (SCENARIOS["paper-case1"],), runs=1, seed=0)
    instances = [("", SCENARIOS["tumble-unknown-H"]), ("", campaign), ("spacecraft", PAPER),
                 ("sensors", SensorConfig()), ("estimator", EstimatorConfig()), ("planner", PlannerConfig()),
                 ("dispersions", Dispersions()), ("orbit", OrbitConfig()), ("environment", EnvironmentConfig()),
                 ("control", ControlConfig()), ("reference", ReferenceConfig()),
                 ("model", ModelConfig(J_B=PAPER.J_B, I_w=0.001, sigma_gyro=5e-4, sigma_wheel=2.0))]
    paths = set()
    for table, obj in instances:
        for f in dataclasses.fields(obj):
            if _numeric(getattr(obj, f.name)):
                paths.add(f"{table}.{f.name}" if table else f.name)
    return sorted(paths)


def test_every_numeric_field_has_a_range():
    assert set(numeric_fields()) == set(RANGES)


@pytest.mark.parametrize("name", sorted(RANGES))
def test_every_range_is_documented_with_its_bounds(name):
    low, high, _ = RANGES[name]
    rows = [line for line in DOCS.splitlines() if line.startswith(f"| `{file_key(name)}`")]
    assert len(rows) == 1, f"docs/scenarios.md lists {file_key(name)!r} {len(rows)} times"
    assert number_text(low) in rows[0] and number_text(high) in rows[0], rows[0]


def test_file_keys_of_fields():
    assert file_key("spacecraft.spin_axes_B") == "[wheels] axes"
    assert file_key("spacecraft.max_wheel_torque") == "[wheels] max_torque"
    assert file_key("spacecraft.J_B") == "[spacecraft] J_B"
    assert file_key("sensors.sigma_gyro") == "[sensors] sigma_gyro"
    assert file_key("duration") == "duration"
    assert {file_key(f"spacecraft.{f}") for f in WHEEL_KEYS.values()} == {f"[wheels] {k}" for k in WHEEL_KEYS}


def scalar_file_fields():
    """(range name, table, key) of the scenario file's scalar numeric keys."""
    out = []
    for name in RANGES:
        table, _, field = name.rpartition(".")
        if table in ("dispersions",) or name in ("runs", "series_interval", "omega0_BN_B", "nu0") \
                or field in ("J_B", "spin_axes_B", "wheel_positions_B", "theta0", "residual_torque_N", "residual_torque_B"):
            continue
        key = {v: k for k, v in WHEEL_KEYS.items()}.get(field, field) if table == "spacecraft" else field
        out.append((name, "wheels" if key in WHEEL_KEYS else table, key))
    return out


@pytest.mark.parametrize("name, table, key", scalar_file_fields())
def test_a_value_beyond_either_bound_is_refused_naming_the_key_and_the_limit(tmp_path, name, table, key):
    low, high, _ = RANGES[name]
    integer = isinstance(low, int) and isinstance(high, int)
    below = low - 1 if integer or low < 0 else -1.0  # a signed angle's lower bound is negative
    for value, limit in ((high + 1 if integer else high * 1.001, high), (below, low)):
        path = tmp_path / "s.toml"
        head = f"{key} = {toml_value(value)}\n" if not table else f"[{table}]\n{key} = {toml_value(value)}\n"
        path.write_text('base = "paper-case3"\n' + head)
        with pytest.raises(ScenarioFileError) as e:
            scenario_from_toml(path)
        message = str(e.value)
        assert f"{file_key(name)} must be" in message and number_text(limit) in message, message
        assert not re.search(r"spin_axes_B|max_wheel_|wheel_coulomb|wheel_viscous|\b(sensors|planner|estimator)\.",
                             message)
