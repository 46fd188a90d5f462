import re
import textwrap

import numpy as np
import pyarrow.parquet as pq
import pytest

from testbed.campaign.cluster import dask_client
from testbed.campaign.draws import tilt_axes
from testbed.campaign.execute import run_campaign, run_specs
from testbed.campaign.spec import Campaign, Dispersions, campaign_from_toml
from testbed.campaign.store import CampaignBusyError
from testbed.campaign.report import PERCENTILES, scenario_statistics, write_report
from testbed.cli import main
from testbed.geometry import axis_angles_deg
from testbed.config import SCENARIOS, get_scenario

SMALL = """
    name = "small"
    scenarios = ["paper-case2", "paper-case3", "paper-fig18"]
    runs = 2
    seed = 11
    duration = 30
    series_interval = 10
    [dispersions]
    axis_misalignment_deg = 0.5
    estimate_error_deg = 1.0
    noise_scale_sigma = 0.2
    inertia_scale_sigma = 0.05
"""


def write(tmp_path, text, name="c.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


@pytest.fixture(scope="module")
def client2():
    with dask_client(workers=2, dashboard=False) as client:
        yield client


@pytest.fixture(scope="module")
def client1():
    with dask_client(workers=1, dashboard=False) as client:
        yield client


def assert_same_table(a, b, ignore=()):
    """Equal column by column, NaN equal to NaN (Table.equals says NaN != NaN)."""
    assert a.column_names == b.column_names and a.schema == b.schema
    for name in a.column_names:
        if name not in ignore:
            np.testing.assert_array_equal(a[name].to_numpy(zero_copy_only=False),
                                          b[name].to_numpy(zero_copy_only=False), err_msg=name)


def test_two_workers_give_the_one_worker_tables(tmp_path, client1, client2):
    campaign = campaign_from_toml(write(tmp_path, SMALL))
    assert len(client2.scheduler_info()["workers"]) == 2
    two = run_campaign(campaign, tmp_path / "two", client2)
    one = run_campaign(campaign, tmp_path / "one", client1)
    assert (two.total, two.completed, two.failed, two.skipped) == (6, 6, 0, 0)
    s2, s1 = pq.read_table(two.summary_path), pq.read_table(one.summary_path)
    assert_same_table(s2, s1, ignore=("wall_s",))
    assert_same_table(pq.read_table(two.series_path), pq.read_table(one.series_path))
    assert s2["scenario"].to_pylist() == ["paper-case2", "paper-case3", "paper-fig18"] * 2
    # Common random numbers: run i of every scenario has the same seed and draws; runs differ.
    rows = s2.to_pylist()
    for col in ("seed", "misalignment_deg_1", "estimate_error_deg_4", "noise_scale_wheel", "inertia_scale_z"):
        assert rows[0][col] == rows[1][col] == rows[2][col] != rows[3][col]
    series = pq.read_table(two.series_path)
    assert sorted(set(series["t"].to_pylist())) == [0.0, 10.0, 20.0, 30.0]
    assert series.num_rows == 6 * 4


def test_failing_run_is_recorded_and_the_rest_complete(tmp_path, client2):
    # Log-sigma 2 on the inertia gives run 1 of seed 1 a bus remainder that is not positive definite.
    campaign = Campaign("failing", (get_scenario("paper-fig18").replace(duration=20.0),), runs=4, seed=1,
                        dispersions=Dispersions(inertia_scale_sigma=2.0))
    out = run_campaign(campaign, tmp_path, client2)
    assert (out.completed, out.failed) == (3, 1)
    rows = pq.read_table(out.summary_path).to_pylist()
    assert [r["status"] for r in rows] == ["completed", "failed", "completed", "completed"]
    assert rows[1]["error"].startswith("ValueError: the bus ([spacecraft] J_B minus the wheels)")
    assert rows[1]["param_error_norm"] is None and rows[0]["error"] is None
    assert set(pq.read_table(out.series_path)["run"].to_pylist()) == {0, 2, 3}
    # Re-running skips the completed runs and retries the failed one.
    again = run_campaign(campaign, tmp_path, client2)
    assert (again.skipped, again.completed, again.failed) == (3, 0, 1)


def test_interrupted_campaign_keeps_what_completed_and_resumes(tmp_path, client2):
    campaign = Campaign("stop", (get_scenario("paper-case2").replace(duration=20.0),), runs=4, seed=5)

    def stop_after_two(done, total, row):
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_campaign(campaign, tmp_path, client2, progress=stop_after_two)
    kept = pq.read_table(tmp_path / "summary.parquet")
    assert kept.num_rows == 2 and set(kept["status"].to_pylist()) == {"completed"}
    resumed = run_campaign(campaign, tmp_path, client2)
    assert (resumed.skipped, resumed.completed) == (2, 2)
    full = pq.read_table(resumed.summary_path)
    assert full["run"].to_pylist() == [0, 1, 2, 3]
    assert set(kept["config_hash"].to_pylist()) <= set(full["config_hash"].to_pylist())


def test_cli_campaign_on_an_existing_scheduler_then_report(tmp_path, client2, capsys):
    path = write(tmp_path, SMALL.replace("runs = 2", "runs = 1"))
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--scheduler", client2.scheduler.address, "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert err.startswith("dask dashboard: ") and err.count("\n") == 1  # no progress off a terminal, no failure
    assert main(["report", str(out)]) == 0
    table = capsys.readouterr().out
    assert "| runs completed | 1/1 | 1/1 | 1/1 |" in table
    assert (out / "report.md").read_text().strip() == table.strip()
    assert (out / "param_error_fan.png").stat().st_size > 10_000
    assert main(["campaign", str(path), "--scheduler", client2.scheduler.address, "--workers", "2"]) == 2


def test_report_statistics_are_the_percentiles_of_completed_runs(tmp_path, client2):
    campaign = Campaign("stats", (get_scenario("paper-fig18").replace(duration=20.0),), runs=4, seed=1,
                        dispersions=Dispersions(inertia_scale_sigma=2.0))
    out = run_campaign(campaign, tmp_path, client2)
    summary = pq.read_table(out.summary_path)
    stats = scenario_statistics(summary)["paper-fig18"]
    assert (stats["runs"], stats["completed"]) == (4, 3)
    finals = [r["param_error_norm"] for r in summary.to_pylist() if r["status"] == "completed"]
    assert stats["param_error_norm"] == pytest.approx(np.percentile(finals, PERCENTILES), rel=1e-12)
    worst = [max(r[f"axis_error_deg_{i}"] for i in range(1, 5)) for r in summary.to_pylist() if r["error"] is None]
    assert stats["axis_error_deg_max"][1] == pytest.approx(np.median(worst), rel=1e-12)
    table, paths = write_report(tmp_path)
    assert "3/4" in table and [p.name for p in paths] == ["report.md", "param_error_fan.png"]


def test_seeds_come_from_the_campaign_seed_sequence():
    campaign = Campaign("seeds", (get_scenario("paper-case2"), get_scenario("paper-fig18")), runs=3, seed=42)
    specs = run_specs(campaign)
    for spec in specs:
        child = np.random.SeedSequence(42).spawn(3)[spec.index]
        noise = child.spawn(4)[0]
        assert spec.seed == int(noise.generate_state(1, np.uint64)[0]) >> 1
    assert len({s.seed for s in specs}) == 3
    assert len({s.key for s in specs}) == 6
    assert run_specs(campaign) == specs  # same seed, same plan


def test_tilt_moves_each_axis_by_the_reported_angle():
    axes = np.array(get_scenario("paper-case1").spacecraft.G_B.T)
    tilted, angle = tilt_axes(axes, 2.0, np.random.default_rng(3))
    assert np.allclose(np.linalg.norm(tilted, axis=1), 1.0, atol=1e-15)
    assert np.allclose(axis_angles_deg(tilted.T, axes.T), angle, atol=1e-12)
    # Gaussian per transverse direction: the angle is Rayleigh, mean sigma sqrt(pi / 2).
    many = np.repeat(axes[:1], 20000, axis=0)
    _, angle = tilt_axes(many, 2.0, np.random.default_rng(4))
    assert np.mean(angle) == pytest.approx(2.0 * np.sqrt(np.pi / 2), rel=0.02)
    untouched, zero = tilt_axes(axes, 0.0, np.random.default_rng(3))
    assert np.array_equal(untouched, axes / np.linalg.norm(axes, axis=1, keepdims=True)) and not zero.any()


def test_truth_initial_estimate_is_the_true_axes_tilted():
    campaign = Campaign("truth", (get_scenario("paper-fig18"),), runs=2, seed=0,
                        dispersions=Dispersions(axis_misalignment_deg=1.0, estimate_error_deg=0.5,
                                                initial_estimate="truth"))
    for spec in run_specs(campaign):
        d = spec.draws
        assert np.allclose(axis_angles_deg(np.array(d.theta0).T, np.array(d.true_axes).T), d.estimate_error_deg)


def test_shipped_example_and_scenario_files(tmp_path):
    c = campaign_from_toml("examples/campaign_paper_methods.toml")
    assert [s.name for s in c.scenarios] == ["paper-case2", "paper-case3", "paper-fig18"]
    assert c.runs == 100 and all(s.duration == 5000 for s in c.scenarios)
    assert c.dispersions.axis_misalignment_deg == 0.5
    write(tmp_path, 'base = "paper-case3"\nname = "long-horizon"\n[planner]\nhorizon = 20\n', "rh.toml")
    c = campaign_from_toml(write(tmp_path, 'scenarios = ["rh.toml", "paper-case3"]\nruns = 1\nseed = 0\n'))
    assert [s.planner.horizon for s in c.scenarios] == [20, 10] and c.name == "c"


BAD = {
    "malformed TOML": ("runs = = 2", "malformed TOML"),
    "missing runs": ('scenarios = ["paper-case1"]\nseed = 0', "missing 'runs'"),
    "unknown top key": ('scenarios = ["paper-case1"]\nruns = 2\nseed = 0\nrun = 3', "did you mean 'runs'"),
    "unknown table": ('scenarios = ["paper-case1"]\nruns = 2\nseed = 0\n[dispersion]\nx = 1',
                      "did you mean 'dispersions'"),
    "unknown dispersion": ('scenarios = ["paper-case1"]\nruns = 2\nseed = 0\n[dispersions]\naxis_misalignment = 1',
                           "did you mean 'axis_misalignment_deg'"),
    "negative sigma": ('scenarios = ["paper-case1"]\nruns = 2\nseed = 0\n[dispersions]\nestimate_error_deg = -1',
                       "[dispersions] estimate_error_deg must be a number in [0, 90] deg"),
    "bad initial estimate": ('scenarios = ["paper-case1"]\nruns = 2\nseed = 0\n[dispersions]\n'
                             'initial_estimate = "nominal"', "[dispersions] initial_estimate must be one of"),
    "zero runs": ('scenarios = ["paper-case1"]\nruns = 0\nseed = 0', "runs must be an integer in [1, 10000]"),
    "too many runs": (f"scenarios = {list(SCENARIOS)}\nruns = 10000\nseed = 0".replace("'", '"'),
                      f"runs = 10000 of {len(SCENARIOS)} scenarios is {10000 * len(SCENARIOS)} runs; a campaign holds "
                      "at most 100000"),
    "a billion runs": ('scenarios = ["paper-case1"]\nruns = 1000000000\nseed = 0', "runs must be an integer in [1, 10000], got 1000000000"),
    "fractional duration": ('scenarios = ["paper-case1"]\nruns = 1\nseed = 0\nduration = 20.5', "scenario paper-case1: duration = 20.5 s must be a whole number of control_dt = 1 s"),
    "unsafe name": ('name = "../up"\nscenarios = ["paper-case1"]\nruns = 1\nseed = 0', "name = '../up' is not a safe file name"),
    "negative seed": ('scenarios = ["paper-case1"]\nruns = 1\nseed = -3', "seed must be an integer in [0, 9223372036854775807]"),
    "unknown scenario": ('scenarios = ["paper-case9"]\nruns = 1\nseed = 0', "unknown scenario 'paper-case9'"),
    "missing scenario file": ('scenarios = ["nope.toml"]\nruns = 1\nseed = 0', "does not exist"),
    "scenario listed twice": ('scenarios = ["paper-case1", "paper-case1"]\nruns = 1\nseed = 0', "listed twice"),
    "scenario not a name": ('scenarios = [3]\nruns = 1\nseed = 0', "scenario names or .toml paths"),
    "bad plant": ('scenarios = ["paper-case1"]\nruns = 1\nseed = 0\nplant = "bullet"', "plant must be one of"),
    "negative duration": ('scenarios = ["paper-case1"]\nruns = 1\nseed = 0\nduration = -5', "duration must be a number in [0.01, 1e7] s"),
    "series off the step grid": ('scenarios = ["paper-case1"]\nruns = 1\nseed = 0\nseries_interval = 2.5',
                                 "series_interval = 2.5 s must be a whole number"),
    "dispersions not a table": ('scenarios = ["paper-case1"]\nruns = 1\nseed = 0\ndispersions = 1',
                                "dispersions must be a table"),
}


@pytest.mark.parametrize("case", BAD)
def test_malformed_campaign_file_names_the_field(tmp_path, case):
    text, message = BAD[case]
    with pytest.raises(ValueError, match=re.escape(message)):
        campaign_from_toml(write(tmp_path, text))


def test_missing_campaign_file():
    with pytest.raises(ValueError, match="does not exist"):
        campaign_from_toml("no/such/campaign.toml")


def test_a_damaged_per_run_file_is_re_run_and_said_so(tmp_path, client2, capsys):
    path = write(tmp_path, 'name = "damaged"\nscenarios = ["paper-fig18"]\nruns = 3\nseed = 4\nduration = 10\n')
    out = tmp_path / "out"
    argv = ["campaign", str(path), "--scheduler", client2.scheduler.address, "--out", str(out)]
    assert main(argv) == 0
    first = pq.read_table(out / "summary.parquet")
    series_files = sorted((out / "runs").glob("*.series.parquet"))
    summary_files = sorted((out / "runs").glob("*.summary.parquet"))
    series_files[1].write_bytes(series_files[1].read_bytes()[:100])  # cut short, as by a full disk
    summary_files[2].write_bytes(b"")  # emptied
    capsys.readouterr()
    assert main(argv) == 0
    err, stdout = capsys.readouterr()[::-1]
    damaged = sorted(p.name.split(".")[0] for p in (series_files[1], summary_files[2]))
    assert (f"re-ran 2 runs whose result files could not be trusted (moved to {out / 'damaged'}): "
            f"{', '.join(damaged)}") in err
    kept = sorted(p.name for p in (out / "damaged").iterdir())  # moved aside, not deleted
    assert {series_files[1].name, summary_files[2].name} <= set(kept)
    assert "2 completed, 0 failed, 1 completed before" in stdout
    again = pq.read_table(out / "summary.parquet")
    assert again["run"].to_pylist() == [0, 1, 2] and set(again["status"].to_pylist()) == {"completed"}
    assert_same_table(again, first, ignore=("wall_s",))  # the re-runs reproduce the lost results


def test_two_campaigns_on_one_directory_are_prevented_by_a_lock(tmp_path, client2, capsys):
    import subprocess
    import sys

    out = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time\n"
                               "from testbed.campaign.store import campaign_lock\n"
                               "with campaign_lock(sys.argv[1]):\n"
                               "    print('locked', flush=True)\n"
                               "    time.sleep(60)\n", str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        campaign = Campaign("locked", (get_scenario("paper-fig18").replace(duration=2.0),), runs=1, seed=0)
        with pytest.raises(CampaignBusyError, match=f"in use by another campaign \\(pid {holder.pid}\\)"):
            run_campaign(campaign, out, client2)
        path = write(tmp_path, 'scenarios = ["paper-fig18"]\nruns = 1\nseed = 0\nduration = 2\n')
        assert main(["campaign", str(path), "--scheduler", client2.scheduler.address, "--out", str(out)]) == 1
        assert capsys.readouterr().err.strip().splitlines() == [
            f"testbed: error: campaign directory {out} is in use by another campaign (pid {holder.pid}); "
            "wait for it to finish or give another --out"]
        assert not (out / "runs").exists()
    finally:
        holder.kill()
        holder.wait()
    # The lock goes with its process.
    assert run_campaign(campaign, out, client2).completed == 1


def test_report_gives_the_mean_nees_and_the_band_of_a_consistent_filter():
    import pyarrow as pa
    from scipy.stats import chi2

    nees = np.random.default_rng(7).chisquare(12, size=40)
    table = pa.table({"scenario": ["a"] * 40, "status": ["completed"] * 40, "theta_nees": nees,
                      **{f"theta_hat_{i + 1}": np.zeros(40) for i in range(12)},
                      **{name: np.zeros(40) for name in ("param_error_norm", "axis_error_deg_1", "max_excitation_norm",
                                                         "max_bus_rate", "momentum_error_norm", "wall_s")}})
    mean, low, high = scenario_statistics(table)["a"]["nees"]
    assert mean == pytest.approx(nees.mean())
    assert (low, high) == pytest.approx((chi2.ppf(0.025, 480) / 40, chi2.ppf(0.975, 480) / 40))
    assert low < mean < high
