"""Campaign files (format in :mod:`testbed.campaign`): the :class:`Campaign` and its dispersions."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from testbed.config import Scenario, get_scenario
from testbed.config.files import (ScenarioFileError, check_keys, default_name, is_scenario_file, read_toml,
                                  scenario_from_toml, validated)
from testbed.config.kinds import KINDS
from testbed.config.validation import (MAX_SEED, require_choice, require_file_stem, require_in_range,
                                       require_integer)

TOP_LEVEL = ("name", "scenarios", "runs", "seed", "duration", "plant", "series_interval", "dispersions")
INITIAL_ESTIMATES = ("base", "truth")
MAX_CAMPAIGN_RUNS = 100_000  # runs x scenarios: every run is planned (and its files checked) up front
TARGETS = ("both", "truth", "model")  # what a scale dispersion changes: the truth, the filter's model, or both
SIGMAS = ("axis_misalignment_deg", "estimate_error_deg", "noise_scale_sigma", "inertia_scale_sigma",
          "wheel_inertia_scale_sigma", "orbit_phase_deg", "inclination_sigma_deg", "residual_torque_sigma")
#: The dispersions of a scenario in orbit (its [orbit] and [environment]).
IN_ORBIT = ("orbit_phase_deg", "inclination_sigma_deg", "residual_torque_sigma")


@dataclass(frozen=True)
class Dispersions:
    """How the runs of a campaign differ (all 0: only the sensor noise seed differs).

    axis_misalignment_deg : 1-sigma tilt [deg] of each true spin axis, per transverse direction
    estimate_error_deg : 1-sigma tilt [deg] of each axis of the initial estimate theta_hat(0)
    initial_estimate : what ``estimate_error_deg`` tilts: 'base' (the scenario's theta0) or
        'truth' (the run's dispersed true axes)
    noise_scale_sigma : log-sigma [-] of the factors on sigma_gyro and sigma_wheel
    inertia_scale_sigma : log-sigma [-] of the factors on the principal moments of J
    wheel_inertia_scale_sigma : log-sigma [-] of a factor on each wheel's spin inertia I_w
    noise_applies_to, inertia_applies_to, wheel_inertia_applies_to : what that scale changes:
        'both' (the truth and the filter's model, which then agree: the paper's assumption),
        'truth' (the filter keeps the scenario's value) or 'model' (the truth keeps its value:
        a model error)
    orbit_phase_deg : half-width [deg] of a uniform draw of the argument of latitude at t = 0
        about the scenario's (180: anywhere on the orbit)
    inclination_sigma_deg : 1-sigma [deg] of the inclination about the scenario's (kept in [0, 180])
    residual_torque_sigma : 1-sigma [N m] per axis of a constant residual torque in B added to
        the truth's (the filter is not told)
    """

    axis_misalignment_deg: float = 0.0
    estimate_error_deg: float = 0.0
    initial_estimate: str = "base"
    noise_scale_sigma: float = 0.0
    inertia_scale_sigma: float = 0.0
    wheel_inertia_scale_sigma: float = 0.0
    noise_applies_to: str = "both"
    inertia_applies_to: str = "both"
    wheel_inertia_applies_to: str = "both"
    orbit_phase_deg: float = 0.0
    inclination_sigma_deg: float = 0.0
    residual_torque_sigma: float = 0.0

    def __post_init__(self) -> None:
        for f in SIGMAS:
            require_in_range(getattr(self, f), f"dispersions.{f}")
        require_choice(self.initial_estimate, "dispersions.initial_estimate", INITIAL_ESTIMATES)
        for f in ("noise_applies_to", "inertia_applies_to", "wheel_inertia_applies_to"):
            require_choice(getattr(self, f), f"dispersions.{f}", TARGETS)

    def changes_truth(self) -> list[str]:
        """The dispersions (names) with sigma > 0 that change the true spacecraft."""
        out = ["axis_misalignment_deg"] if self.axis_misalignment_deg else []
        return out + [f"{q}_scale_sigma" for q in ("inertia", "wheel_inertia")
                      if getattr(self, f"{q}_scale_sigma") and getattr(self, f"{q}_applies_to") != "model"]


@dataclass(frozen=True)
class Campaign:
    """Scenarios run ``runs`` times each with dispersions drawn from ``seed``.

    The scenarios carry the campaign's duration already; ``series_interval`` [s] must be a
    whole number of every scenario's control_dt. ``scenario_dispersions``, when given, holds
    one :class:`Dispersions` per scenario (a sweep) in place of ``dispersions``.
    """

    name: str
    scenarios: tuple[Scenario, ...]
    runs: int
    seed: int
    plant: str = "mujoco"
    series_interval: float = 10.0
    dispersions: Dispersions = Dispersions()
    scenario_dispersions: tuple[Dispersions, ...] = ()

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
        KINDS["plant"].require(self.plant)
        require_in_range(self.series_interval, "series_interval")
        for s in self.scenarios:
            series_stride(self.series_interval, s)
        if self.scenario_dispersions and len(self.scenario_dispersions) != len(self.scenarios):
            raise ValueError(f"scenario_dispersions has {len(self.scenario_dispersions)} entries for "
                             f"{len(self.scenarios)} scenarios")
        for s, d in zip(self.scenarios, self.dispersions_per_scenario()):
            truth = d.changes_truth()
            in_orbit = [f for f in IN_ORBIT if getattr(d, f)]
            if in_orbit and (s.orbit is None or s.environment is None):
                raise ValueError(f"dispersions.{in_orbit[0]} disperses the orbit and environment, and scenario "
                                 f"{s.name!r} has no [orbit]/[environment]: set it to 0 or choose an in-orbit scenario")
            if s.spacecraft.mjcf is not None and truth:
                raise ValueError(f"dispersions.{truth[0]} changes the truth, and scenario {s.name!r}'s truth is the "
                                 f"MJCF file {s.spacecraft.mjcf}: set it to 0 (or its applies_to to 'model')")

    def dispersions_per_scenario(self) -> tuple[Dispersions, ...]:
        """The :class:`Dispersions` of each scenario, in the order of ``scenarios``."""
        return self.scenario_dispersions or (self.dispersions,) * len(self.scenarios)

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
    if is_scenario_file(entry):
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
    top = {k: doc[k] for k in ("runs", "seed", "plant", "series_interval") if k in doc}
    levels = {k: v for k, v in table.items() if isinstance(v, list)}
    if not levels:
        dispersions = validated(str(path), lambda: Dispersions(**table))
        return validated(str(path), lambda: Campaign(name=doc.get("name", default_name(path)),
                                                      scenarios=tuple(scenarios), dispersions=dispersions, **top))
    variants, per_scenario = _sweep(path, table, levels, scenarios)
    return validated(str(path), lambda: Campaign(name=doc.get("name", default_name(path)), scenarios=variants,
                                                  scenario_dispersions=per_scenario, **top))


def _sweep(path: Path, table: dict, levels: dict, scenarios: list[Scenario]):
    """Lists in ``[dispersions]`` are the levels of a sweep: level i takes entry i of every list
    (the lists have one length), and every scenario runs at every level, named
    ``"<scenario> [<key>=<value>, ...]"``. Run j of every variant sees the same draws."""
    lengths = {len(v) for v in levels.values()}
    if len(lengths) != 1 or 0 in lengths:
        raise ScenarioFileError(f"{path}: [dispersions]: the lists {', '.join(levels)} are the levels of one sweep "
                                "and must have one length >= 1")
    variants, per_scenario = [], []
    for i in range(lengths.pop()):
        values = {k: v[i] for k, v in levels.items()}
        d = validated(f"{path}: level {i + 1} of the sweep", lambda: Dispersions(**{**table, **values}))
        label = ", ".join(f"{k}={v:g}" if isinstance(v, (int, float)) else f"{k}={v}" for k, v in values.items())
        for s in scenarios:
            variants.append(validated(str(path), lambda s=s: s.replace(name=f"{s.name} [{label}]")))
            per_scenario.append(d)
    return tuple(variants), tuple(per_scenario)
