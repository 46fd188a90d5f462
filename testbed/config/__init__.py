"""Configuration, the ground floor of the harness: plain frozen dataclasses validated on construction.

:mod:`~testbed.config.validation` (shared validators), :mod:`~testbed.config.spacecraft`
(the spacecraft and its presets), :mod:`~testbed.config.scenario` (sensors, estimator,
planner, the filter's model, the run), :mod:`~testbed.config.registry` (registered scenarios),
:mod:`~testbed.config.files` (scenario TOML files) and :mod:`~testbed.config.mjcf` (MJCF:
a spacecraft read from a user's file, checked, or built from a configuration).
"""

from testbed.config.registry import SCENARIOS, get_scenario
from testbed.config.scenario import EstimatorConfig, ModelConfig, PlannerConfig, Scenario, SensorConfig
from testbed.config.spacecraft import PAPER, PRESETS, REALIZABLE, SpacecraftConfig

__all__ = ["PAPER", "PRESETS", "REALIZABLE", "SCENARIOS", "EstimatorConfig", "ModelConfig", "PlannerConfig", "Scenario",
           "SensorConfig", "SpacecraftConfig", "get_scenario"]
