"""Dispersions of the orbit and the environment: drawn from their own stream, applied to the run,
refused for a scenario in the vacuum."""

import numpy as np
import pytest

from testbed.campaign.draws import dispersed_scenario
from testbed.campaign.execute import run_specs
from testbed.campaign.spec import Campaign, Dispersions
from testbed.config import get_scenario

BASE = dict(axis_misalignment_deg=0.5, estimate_error_deg=1.0, noise_scale_sigma=0.2)
ORBIT = dict(orbit_phase_deg=180.0, inclination_sigma_deg=10.0, residual_torque_sigma=5e-7)


def specs(dispersions, runs=40, name="inorbit-case3-best"):
    return run_specs(Campaign("c", (get_scenario(name),), runs=runs, seed=23, dispersions=Dispersions(**dispersions)))


def test_orbit_draws_are_applied_and_leave_the_other_draws_as_they_were():
    plain, orbit = specs(BASE), specs({**BASE, **ORBIT})
    base = get_scenario("inorbit-case3-best")
    u0, incl, res = [], [], []
    for a, b in zip(plain, orbit):
        assert a.draws.true_axes == b.draws.true_axes and a.draws.theta0 == b.draws.theta0
        assert a.draws.noise_scale == b.draws.noise_scale and a.seed == b.seed
        scn = dispersed_scenario(b)
        assert scn.orbit.arg_latitude0_deg == b.draws.arg_latitude0_deg
        assert scn.orbit.inclination_deg == b.draws.inclination_deg
        assert scn.environment.residual_torque_B == b.draws.residual_torque_B
        assert scn.environment.residual_torque_walk == base.environment.residual_torque_walk
        u0.append(b.draws.arg_latitude0_deg)
        incl.append(b.draws.inclination_deg)
        res.append(np.array(b.draws.residual_torque_B) - base.environment.residual_torque_B)
        # Without the orbit dispersions the run keeps the scenario's orbit and torque.
        assert dispersed_scenario(a).orbit == base.orbit and dispersed_scenario(a).environment == base.environment
    assert min(u0) < -90 and max(u0) > 90 and all(-180 <= u < 180 for u in u0)  # anywhere on the orbit
    assert 5.0 < np.std(incl) < 15.0 and all(0 <= i <= 180 for i in incl)
    assert 3e-7 < np.std(res) < 7e-7
    assert "residual_torque_B_x" in orbit[0].draws.columns() and "inclination_deg" in orbit[0].draws.columns()


def test_orbit_dispersions_refused_for_a_scenario_in_the_vacuum():
    with pytest.raises(ValueError, match="dispersions.orbit_phase_deg disperses the orbit.*'case3-best'"):
        specs({"orbit_phase_deg": 10.0}, runs=1, name="case3-best")
    with pytest.raises(ValueError, match=r"\[dispersions\] residual_torque_sigma must be a number in \[0, 0.001\]"):
        Dispersions(residual_torque_sigma=1.0)
    assert "residual_torque_B_x" not in specs(BASE, runs=1, name="case3-best")[0].draws.columns()
