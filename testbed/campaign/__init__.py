"""Monte Carlo campaigns: many dispersed runs of one or more scenarios, on Dask.

Modules: :mod:`~testbed.campaign.spec` (campaign files), :mod:`~testbed.campaign.draws`
(dispersions and seeds), :mod:`~testbed.campaign.execute` (runs on a Dask client),
:mod:`~testbed.campaign.store` (Parquet results), :mod:`~testbed.campaign.cluster` (the Dask
client), :mod:`~testbed.campaign.report` (tables and fan chart).

A campaign file is TOML (``examples/campaign_paper_methods.toml``)::

    name = "paper-methods"        # default: the file name without .toml
    scenarios = ["paper-case2", "paper-case3", "paper-fig18"]
    runs = 100                    # runs per scenario
    seed = 2015                   # campaign seed
    duration = 5000               # [s] for every scenario (default: each scenario's own)
    plant = "mujoco"              # or "analytic"
    series_interval = 10          # [s] between stored time-series samples

    [dispersions]
    axis_misalignment_deg = 0.5   # 1-sigma tilt of each true spin axis [deg]
    estimate_error_deg = 1.0      # 1-sigma tilt of each axis of theta_hat(0) [deg]
    initial_estimate = "base"     # tilt the scenario's theta_hat(0), or "truth": the run's true axes
    noise_scale_sigma = 0.2       # relative 1-sigma of the gyro and wheel-rate noise levels
    inertia_scale_sigma = 0.05    # relative 1-sigma of the principal moments of J
    wheel_inertia_scale_sigma = 0 # relative 1-sigma of each wheel's spin inertia
    inertia_applies_to = "both"   # also noise_, wheel_inertia_: "both", "truth" or "model"

``scenarios`` lists registered scenarios (``testbed list``) or scenario files (names ending
in ``.toml``, relative to the campaign file; see :mod:`testbed.config.files`); their names
must differ. Only ``scenarios``, ``runs`` and ``seed`` are required; every dispersion
defaults to 0 (none). The seeds inside scenario files are not used: each run's seeds come
from the campaign seed.

Dispersions, drawn independently for every run:

* a **tilt** moves a unit axis ``a`` to ``cos|phi| a + sin|phi| phi/|phi|``, with ``phi``
  normal to ``a`` and Gaussian with ``sigma`` per transverse direction, so the tilt angle
  ``|phi|`` is Rayleigh distributed (mean 1.25 sigma). ``axis_misalignment_deg`` tilts the
  true axes (the paper's theta) away from the scenario's; ``estimate_error_deg`` tilts the
  initial estimate's axes away from the scenario's ``theta0`` (``initial_estimate =
  "base"``) or away from the run's own true axes (``"truth"``: the initial error is then
  exactly the dispersion);
* a **scale** is a log-normal factor ``exp(sigma z)``, median 1: one for the gyro and one
  for the wheel-rate noise level, one per principal axis of J
  (``J' = S J S``, ``S = diag(sqrt(f_x), sqrt(f_y), sqrt(f_z))``) and one per wheel's spin
  inertia. Each applies to the truth and the filter's model (``"both"``, the default: the
  filter knows the noise levels and the inertias, as the paper assumes), to the truth only
  (the filter keeps the scenario's value) or to the model only (a model error); see
  :func:`testbed.campaign.draws.dispersed_scenario`. A truth that is an MJCF file cannot be
  dispersed;
* a **list** of values is a sweep: level i takes entry i of every list, and every scenario
  runs at every level (``"<scenario> [key=value, ...]"``) with the same draws.

Seeds: run ``i`` draws from ``numpy.random.SeedSequence(seed).spawn(runs)[i]``, whose four
children feed the sensor noise, the true-axis tilts, the estimate tilts and the scales.
Every scenario's run ``i`` therefore sees the same draws (common random numbers: the
scenarios are compared on equal terms), and nothing depends on the worker count or the
order in which runs finish.

Results, in the campaign directory: ``runs/<key>.summary.parquet`` and
``runs/<key>.series.parquet`` as each run finishes (``key`` = scenario, run index and a
hash of the run's full configuration, seed included), then ``summary.parquet`` (one row
per run: scenario, run, seed, config_hash, status, error, the dispersion draws, the
``testbed run --json`` keys with lists flattened to ``name_1..name_n``, wall_s) and
``series.parquet`` (long format: scenario, run, t, param_error_norm,
axis_error_deg_1..n, excitation_norm, momentum_error_norm, trace_P, max_sigma). Running
the same campaign again skips the runs that completed and retries the rest (the hash covers
the configuration, not the testbed's code: after changing the code, use a new directory).
"""

