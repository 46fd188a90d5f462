"""Campaign files (format in :mod:`testbed.campaign`): the :class:`Campaign` and its dispersions."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from testbed.config import Scenario, get_scenario
from testbed.config.files import (ScenarioFileError, check_keys, default_name, read_toml, scenario_from_toml,
                                  validated)
from testbed.config.scenario import PLANTS
from testbed.config.validation import (MAX_SEED, require_choice, require_file_stem, require_in_range,
                                       require_integer)

TOP_LEVEL = ("name", "scenarios", "runs", "seed", "duration", "plant", "series_interval", "dispersions")
INITIAL_ESTIMATES = ("base", "truth")
MAX_CAMPAIGN_RUNS = 100_000  # runs x scenarios: every run is planned (and its files checked) up front




@dataclass(frozen=True)
class Dispersions:
    """How the runs of a campaign differ (all 0: only the sensor noise seed differs).

    axis_misalignment_deg : 1-sigma tilt [deg] of each true spin axis, per transverse direction
    estimate_error_deg : 1-sigma tilt [deg] of each axis of the initial estimate theta_hat(0)
    initial_estimate : what ``estimate_error_deg`` tilts: 'base' (the scenario's theta0) or
        'truth' (the run's dispersed true axes)
    noise_scale_sigma : log-sigma [-] of the factors on sigma_gyro and sigma_wheel
    inertia_scale_sigma : log-sigma [-] of the factors on the principal moments of J
    """

    axis_misalignment_deg: float = 0.0
    estimate_error_deg: float = 0.0
    initial_estimate: str = "base"
    noise_scale_sigma: float = 0.0
    inertia_scale_sigma: float = 0.0

    def __post_init__(self) -> None:
        for f in ("axis_misalignment_deg", "estimate_error_deg", "noise_scale_sigma", "inertia_scale_sigma"):
            require_in_range(getattr(self, f), f"dispersions.{f}")
        require_choice(self.initial_estimate, "dispersions.initial_estimate", INITIAL_ESTIMATES)


@dataclass(frozen=True)
class Campaign:
    """Scenarios run ``runs`` times each with dispersions drawn from ``seed``.

    The scenarios carry the campaign's duration already; ``series_interval`` [s] must be a
    whole number of every scenario's control_dt.
    """

    name: str
    scenarios: tuple[Scenario, ...]
    runs: int
    seed: int
    plant: str = "mujoco"
    series_interval: float = 10.0
    dispersions: Dispersions = Dispersions()

    def __post_init__(self) -> None:
        require_file_stem(self.name, "name")
        if not self.scenarios or not all(isinstance(s, Scenario) for s in self.scenarios):
            raise ValueError("scenarios must list at least one scenario")
        names = [s.name for s in self.scenarios]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ValueError(f"scenarios: {', '.join(repeated)} listed twice; give each scenario its own name")
        require_integer(self.runs, "runs", 1)
        if self.runs * len(self.scenarios) > MAX_CAMPAIGN_RUNS:
            raise ValueError(f"runs = {self.runs} of {len(self.scenarios)} scenarios is "
                             f"{self.runs * len(self.scenarios)} runs; a campaign holds at most {MAX_CAMPAIGN_RUNS}")
        require_integer(self.seed, "seed", 0, MAX_SEED)
        require_choice(self.plant, "plant", PLANTS)
        require_in_range(self.series_interval, "series_interval")
        for s in self.scenarios:
            series_stride(self.series_interval, s)

    def replace(self, **changes) -> "Campaign":
        return dataclasses.replace(self, **changes)


def series_stride(interval: float, scn: Scenario) -> int:
    """Control steps between stored series samples; refuse an interval off the step grid."""
    stride = round(interval / scn.control_dt)
    if stride < 1 or abs(stride * scn.control_dt - interval) > 1e-9 * interval:
        raise ValueError(f"series_interval = {interval} s must be a whole number of {scn.name}'s "
                         f"control_dt = {scn.control_dt} s")
    return stride


def _load_scenario(entry, folder: Path, where: str) -> Scenario:
    if not isinstance(entry, str):
        raise ScenarioFileError(f"{where}: entries must be scenario names or .toml paths, got {entry!r}")
    if entry.endswith(".toml"):
        return scenario_from_toml(folder / entry)
    return validated(where, lambda: get_scenario(entry))


def campaign_from_toml(path: str | Path) -> Campaign:
    """Read and validate a campaign file (format in the module docstring).

    Raises
    ------
    ScenarioFileError
        (a ValueError) naming the file, the field and what to change.
    """
    path = Path(path)
    doc = read_toml(path, "campaign")
    check_keys(doc, TOP_LEVEL, str(path))
    for required in ("scenarios", "runs", "seed"):
        if required not in doc:
            raise ScenarioFileError(f"{path}: missing {required!r} "
                                    "(the format is in docs/campaigns.md and in testbed/campaign/__init__.py)")
    entries = doc["scenarios"]
    if not isinstance(entries, list):
        entries = [entries]
    scenarios = [_load_scenario(e, path.parent, f"{path} scenarios") for e in entries]
    if "duration" in doc:
        scenarios = [validated(f"{path}: scenario {s.name}", lambda s=s: s.replace(duration=doc["duration"]))
                     for s in scenarios]
    table = doc.get("dispersions", {})
    if not isinstance(table, dict):
        raise ScenarioFileError(f"{path}: dispersions must be a table ([dispersions]), got {table!r}")
    fields = tuple(f.name for f in dataclasses.fields(Dispersions))
    check_keys(table, fields, f"{path} [dispersions]")
    dispersions = validated(str(path), lambda: Dispersions(**table))
    top = {k: doc[k] for k in ("runs", "seed", "plant", "series_interval") if k in doc}
    return validated(str(path), lambda: Campaign(name=doc.get("name", default_name(path)), scenarios=tuple(scenarios),
                                                  dispersions=dispersions, **top))
