"""Dispersions that apply to the truth, the filter's model or both, and sweeps over their levels."""

from pathlib import Path

import numpy as np
import pytest

from testbed.campaign.draws import dispersed_scenario
from testbed.campaign.execute import run_specs
from testbed.campaign.spec import Campaign, Dispersions, campaign_from_toml
from testbed.config import ModelConfig, get_scenario
from testbed.config.files import scenario_from_toml


def dispersed(applies_to: str, scn=None):
    d = Dispersions(inertia_scale_sigma=0.1, wheel_inertia_scale_sigma=0.1, noise_scale_sigma=0.2,
                    inertia_applies_to=applies_to, wheel_inertia_applies_to=applies_to, noise_applies_to=applies_to)
    scn = scn or get_scenario("paper-fig18")
    spec = run_specs(Campaign("c", (scn,), runs=1, seed=3, dispersions=d))[0]
    return scn, dispersed_scenario(spec), spec.draws


@pytest.mark.parametrize("applies_to", ["both", "truth", "model"])
def test_a_dispersion_changes_the_truth_the_model_or_both(applies_to):
    base, scn, d = dispersed(applies_to)
    f, w = np.array(d.inertia_scale), np.array(d.wheel_inertia_scale)
    J_true = np.diag(base.spacecraft.J_B_array) * (1.0 if applies_to == "model" else f)
    J_model = np.diag(base.spacecraft.J_B_array) * (1.0 if applies_to == "truth" else f)
    np.testing.assert_allclose(np.diag(scn.spacecraft.J_B_array), J_true, rtol=1e-14)
    np.testing.assert_allclose(np.diag(scn.model_J_B), J_model, rtol=1e-14)
    np.testing.assert_allclose(scn.spacecraft.I_w_array, 1e-3 * (1.0 if applies_to == "model" else w), rtol=1e-14)
    np.testing.assert_allclose(scn.model_I_w, 1e-3 * (1.0 if applies_to == "truth" else w), rtol=1e-14)
    gyro = d.noise_scale[0]
    assert scn.sensors.sigma_gyro == pytest.approx(5e-4 * (1.0 if applies_to == "model" else gyro))
    assert scn.model_sensors.sigma_gyro == pytest.approx(5e-4 * (1.0 if applies_to == "truth" else gyro))
    assert len(w) == 4 and not np.allclose(w, 1.0) and not np.allclose(f, 1.0)


def test_both_keeps_the_old_draws_and_an_explicit_model_is_scaled_too():
    base = get_scenario("paper-fig18")
    one = run_specs(Campaign("c", (base,), runs=2, seed=3, dispersions=Dispersions(inertia_scale_sigma=0.1)))
    two = run_specs(Campaign("c", (base,), runs=2, seed=3,
                             dispersions=Dispersions(inertia_scale_sigma=0.1, wheel_inertia_scale_sigma=0.2)))
    for a, b in zip(one, two):  # the wheel inertias are drawn after everything else
        assert (a.seed, a.draws.true_axes, a.draws.inertia_scale) == (b.seed, b.draws.true_axes, b.draws.inertia_scale)
    assert one[0].draws.wheel_inertia_scale == () and len(two[0].draws.wheel_inertia_scale) == 4
    _, scn, d = dispersed("both", base.replace(model=ModelConfig(J_B=((11.0, 0, 0), (0, 20.0, 0), (0, 0, 60.0)))))
    assert scn.model_J_B[0, 0] == pytest.approx(11.0 * d.inertia_scale[0])


def test_sweep_levels_share_the_draws_and_scale_them():
    c = campaign_from_toml("examples/campaign_model_mismatch.toml")
    assert len(c.scenarios) == 8
    assert c.scenarios[2].name == "paper-case3 [inertia_scale_sigma=0.01, wheel_inertia_scale_sigma=0.01]"
    specs = run_specs(c.replace(runs=1))
    sigmas = [d.inertia_scale_sigma for d in c.dispersions_per_scenario()]
    logs = [np.log(s.draws.inertia_scale) / sigma for s, sigma in zip(specs, sigmas) if sigma]
    for z in logs[1:]:  # run 0 at every level: one direction of the error, scaled by the level
        np.testing.assert_allclose(z, logs[0], rtol=1e-12)
    for spec in specs:
        scn = dispersed_scenario(spec)
        truth = spec.scenario.spacecraft  # keeps its values (the axes come back normalised)
        assert (scn.spacecraft.J_B, scn.spacecraft.I_w) == (truth.J_B, truth.I_w)
    assert np.allclose(np.diag(dispersed_scenario(specs[0]).model_J_B), [10, 20, 60])


def test_truth_dispersions_are_refused_for_an_mjcf_truth(tmp_path):
    mjcf = Path("models/realizable_spacecraft.xml").resolve()
    (tmp_path / "s.toml").write_text(f'base = "paper-fig18"\n[spacecraft]\nmjcf = "{mjcf}"\n')
    assert scenario_from_toml(tmp_path / "s.toml").spacecraft.mjcf is not None
    text = 'scenarios = ["s.toml"]\nruns = 1\nseed = 0\n[dispersions]\n'
    for extra, needle in (("axis_misalignment_deg = 0.5", "axis_misalignment_deg changes the truth"),
                          ("inertia_scale_sigma = 0.05", "inertia_scale_sigma changes the truth")):
        (tmp_path / "c.toml").write_text(text + extra + "\n")
        with pytest.raises(ValueError, match=needle):
            campaign_from_toml(tmp_path / "c.toml")
    (tmp_path / "c.toml").write_text(text + 'inertia_scale_sigma = 0.05\ninertia_applies_to = "model"\n')
    assert campaign_from_toml(tmp_path / "c.toml").dispersions.inertia_applies_to == "model"


@pytest.mark.parametrize("text, needle", [
    ("inertia_scale_sigma = [0.01, 0.05]\nwheel_inertia_scale_sigma = [0.01]", "must have one length"),
    ("inertia_scale_sigma = []", "must have one length"),
    ('inertia_applies_to = "filter"', r"\[dispersions\] inertia_applies_to must be one of"),
    ("inertia_scale_sigma = [0.01, -0.05]",
     r"level 2 of the sweep: \[dispersions\] inertia_scale_sigma must be a number in \[0, 3\]"),
])
def test_bad_sweeps_and_targets_are_refused(tmp_path, text, needle):
    (tmp_path / "c.toml").write_text(f'scenarios = ["paper-fig18"]\nruns = 1\nseed = 0\n[dispersions]\n{text}\n')
    with pytest.raises(ValueError, match=needle):
        campaign_from_toml(tmp_path / "c.toml")
