"""[orbit] and [environment]: defaults, the file's tables, and refusals that name the key."""

import dataclasses
import textwrap

import numpy as np
import pytest

from estimators.gravity_gradient import R_EARTH
from testbed.cli import main
from testbed.config import get_scenario
from testbed.config.environment import EnvironmentConfig, OrbitConfig
from testbed.config.files import ScenarioFileError, scenario_from_toml


def write(tmp_path, body, base="case3-best"):
    p = tmp_path / "orbit.toml"
    p.write_text(f'base = "{base}"\n[spacecraft]\npreset = "realizable"\n' + textwrap.dedent(body))
    return p


def test_vacuum_by_default_and_the_tables_set_the_orbit(tmp_path):
    assert get_scenario("case3-best").orbit is None and get_scenario("case3-best").environment is None
    s = scenario_from_toml(write(tmp_path, """
        [orbit]
        altitude_km = 700
        inclination_deg = 45.0
        [environment]
        residual_torque_N = [1e-6, 0, 0]
        residual_torque_walk = 1e-9
    """))
    assert s.orbit == OrbitConfig(altitude_km=700, inclination_deg=45.0)
    assert s.environment.residual_torque_N == (1e-6, 0.0, 0.0) and s.environment.gravity_gradient
    assert s.orbit.circular_orbit.radius_m == pytest.approx(R_EARTH + 700e3, rel=1e-15)
    assert s.orbit.circular_orbit.inclination_rad == pytest.approx(np.pi / 4)
    # A file on an in-orbit base changes only what it names.
    t = scenario_from_toml(write(tmp_path, "[orbit]\ninclination_deg = 60.0\n", base="inorbit-case3-best"))
    base = get_scenario("inorbit-case3-best")
    assert t.orbit == dataclasses.replace(base.orbit, inclination_deg=60.0) and t.environment == base.environment


@pytest.mark.parametrize("body, needle", [
    ("[orbit]\naltitude_km = -100\n[environment]\n",
     "[orbit] altitude_km must be a height above the Earth's surface in [100, 1e6] km; -100 puts the orbit inside"),
    ("[orbit]\naltitude_km = 50\n[environment]\n", "[orbit] altitude_km must be a number in [100, 1e6] km"),
    ("[orbit]\ninclination_deg = 200\n[environment]\n", "[orbit] inclination_deg must be a number in [0, 180]"),
    ("[orbit]\n[environment]\nresidual_torque_B = [0, nan, 0]\n", "[environment] residual_torque_B contains NaN"),
    ("[orbit]\n[environment]\nresidual_torque_N = [0, inf, 0]\n", "[environment] residual_torque_N contains NaN or inf"),
    ("[orbit]\n[environment]\nresidual_torque_N = [0, 0]\n", "[environment] residual_torque_N must be a list of 3"),
    ("[orbit]\n[environment]\nresidual_torque_walk = -1e-9\n", "[environment] residual_torque_walk must be"),
    ("[orbit]\n[environment]\ngravity_gradient = false\n", "[orbit] is given but [environment] gravity_gradient"),
    ("[orbit]\n", "[orbit] is given but [environment] gravity_gradient"),
    ("[environment]\nresidual_torque_B = [1e-6, 0, 0]\n", "[environment] gravity_gradient = true needs an [orbit]"),
    ("[orbit]\nheight = 3\n[environment]\n", "[orbit]: unknown key 'height'"),
    ("[orbit]\n[environment]\n[estimator]\nsigma_torque0 = 1e-6\nkind = 'rls'\n",
     "[estimator] sigma_torque0 > 0 (residual-torque states) needs [estimator] kind = 'ekf-axes-rates'"),
    ("[orbit]\n[environment]\n[estimator]\nmomentum = 'guessed'\n", "[estimator] momentum must be one of known, propagated"),
])
def test_refusals_name_the_key(tmp_path, body, needle):
    with pytest.raises(ScenarioFileError) as e:
        scenario_from_toml(write(tmp_path, body))
    assert needle in str(e.value), str(e.value)


def test_cli_refuses_in_one_line_with_exit_2(tmp_path, capsys):
    path = write(tmp_path, "[orbit]\naltitude_km = -5\n[environment]\n")
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "-5 puts the orbit inside the Earth" in err[0], err


def test_python_refusals():
    with pytest.raises(ValueError, match=r"\[environment\] gravity_gradient must be true or false"):
        EnvironmentConfig(gravity_gradient=1)
    with pytest.raises(ValueError, match=r"\[orbit\] raan_deg must be a finite|\[orbit\] raan_deg must be a number"):
        OrbitConfig(raan_deg=float("nan"))
    with pytest.raises(ValueError, match="gravity_gradient = true needs an \\[orbit\\]"):
        get_scenario("case3-best").replace(environment=EnvironmentConfig())
