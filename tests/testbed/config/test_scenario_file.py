import re
import textwrap

import numpy as np
import pytest

from testbed.config.files import ScenarioFileError, scenario_from_toml
from testbed.config import get_scenario


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_shipped_example_loads_and_overrides():
    s = scenario_from_toml("examples/case3_long_horizon.toml")
    base = get_scenario("paper-case3")
    assert s.name == "case3-long-horizon" and s.duration == 2000 and s.seed == 4
    assert s.planner.horizon == 20 and s.planner.rho_floor == 0.05 and s.sensors.sigma_wheel == 1.0
    assert s.estimator == base.estimator and s.spacecraft == base.spacecraft


def test_spacecraft_and_wheels_tables(tmp_path):
    p = write(tmp_path, """
        base = "paper-fig18"
        [spacecraft]
        preset = "realizable"
        bus_mass = 250.0
        [wheels]
        axes = [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]]
        max_torque = 0.05
        max_speed = 600.0
        coulomb_friction = 1e-4
        viscous_friction = 1e-6
        [estimator]
        theta0 = [[1, 0.1, 0], [0, 1, 0.1], [0.1, 0, 1], [1, 1, 0.9]]
    """)
    s = scenario_from_toml(p)
    assert s.spacecraft.bus_mass == 250.0 and s.spacecraft.is_physical
    assert np.allclose(s.spacecraft.G_B[:, 3], np.ones(3) / np.sqrt(3))
    assert s.name == "s"
    assert (s.spacecraft.max_wheel_torque, s.spacecraft.max_wheel_speed) == (0.05, 600.0)
    assert (s.spacecraft.wheel_coulomb_friction, s.spacecraft.wheel_viscous_friction) == (1e-4, 1e-6)


BAD = {
    "malformed TOML": ("base = \"paper-case1\"\nduration = = 3", "malformed TOML"),
    "missing base": ("seed = 1", "missing 'base'"),
    "unknown scenario": ('base = "paper-case9"', "unknown scenario"),
    "unknown top key": ('base = "paper-case1"\nduraton = 10', "did you mean 'duration'"),
    "unknown table": ('base = "paper-case1"\n[planer]\nhorizon = 3', "did you mean 'planner'"),
    "unknown table key": ('base = "paper-case3"\n[planner]\nhorizn = 3', "did you mean 'horizon'"),
    "wrong type": ('base = "paper-case1"\nduration = "long"', "duration must be a number in [0.01, 1e7] s, got 'long'"),
    "nan duration": ('base = "paper-case1"\nduration = nan', "duration must be a number in [0.01, 1e7] s"),
    "negative duration": ('base = "paper-case1"\nduration = -5', "duration must be a number in [0.01"),
    "zero duration": ('base = "paper-case1"\nduration = 0', "duration must be a number in [0.01"),
    "inf noise": ('base = "paper-case1"\n[sensors]\nsigma_gyro = inf', "[sensors] sigma_gyro must be a number in [0, 1] rad/s, got inf"),
    "negative noise": ('base = "paper-case1"\n[sensors]\nsigma_wheel = -2.0', "[sensors] sigma_wheel must be a number in [0, 1000] rad/s"),
    "non-integer seed": ('base = "paper-case1"\nseed = 1.5', "seed must be an integer in [0, 9223372036854775807]"),
    "negative seed": ('base = "paper-case1"\nseed = -1', "seed must be an integer in [0, "),
    "horizon 0": ('base = "paper-case3"\n[planner]\nhorizon = 0', "[planner] horizon must be an integer in [1, 1000], got 0"),
    "unknown planner": ('base = "paper-case1"\n[planner]\nkind = "greedy"', "[planner] kind must be one of"),
    "rho floor above start": ('base = "paper-case3"\n[planner]\nrho_floor = 2.0', "rho_floor"),
    "RH without covariance": ('base = "paper-case3"\n[estimator]\nkind = "gradient"', "use [estimator] kind = 'rls'"),
    "negative inertia": ('base = "paper-case1"\n[spacecraft]\nJ_B = [[-10, 0, 0], [0, 20, 0], [0, 0, 60]]', "not all positive"),
    "nonphysical inertia": ('base = "paper-case1"\n[spacecraft]\nallow_nonphysical_inertia = false', "triangle inequality"),
    "zero-length axis": ('base = "paper-case1"\n[wheels]\naxes = [[1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 0]]', "[wheels] axes row 4 has norm 0"),
    "parallel axes": ('base = "paper-case1"\n[wheels]\naxes = [[1, 0, 0], [2, 0, 0], [0, 1, 0], [0, 3, 0]]', "span"),
    "coplanar axes": ('base = "paper-case1"\n[wheels]\naxes = [[1, 0, 0], [0, 1, 0], [1, 1, 0], [1, -1, 0]]', "span"),
    "three wheels": ('base = "paper-case1"\n[wheels]\naxes = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]', "at least 4"),
    "wheel count mismatch": ('base = "paper-case1"\n[wheels]\naxes = [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [1, -1, 1]]', "[estimator] theta0 has 4 rows for 5 wheels"),
    "axes not vectors": ('base = "paper-case1"\n[wheels]\naxes = "x"', "[wheels] axes must be a list of 3-vectors"),
    "unknown preset": ('base = "paper-case1"\n[spacecraft]\npreset = "iss"', "unknown 'iss'"),
    "table as value": ('base = "paper-case1"\nplanner = 3', "planner must be a table"),
    "bool as number": ('base = "paper-case1"\n[estimator]\ngamma = true', "[estimator] gamma must be a number in [1e-9, 1e6]"),
    "negative torque limit": ('base = "paper-case1"\n[wheels]\nmax_torque = -1.0', "[wheels] max_torque must be a number in [1e-9, 1000] N m, or inf"),
    "wheel key in spacecraft": ('base = "paper-case1"\n[spacecraft]\nmax_wheel_speed = 5.0', "unknown key"),
    "window float": ('base = "paper-case2"\n[planner]\nwindow = 2.5', "[planner] window must be an integer in [1, 1000]"),
    "physics step not dividing": ('base = "paper-case1"\nphysics_dt = 0.3', "physics_dt = 0.3 s must divide control_dt"),
    "physics step above control": ('base = "paper-case1"\nphysics_dt = 2.0', "physics_dt must be a number in [0.0001, 1] s"),
    "physics step zero": ('base = "paper-case1"\nphysics_dt = 0', "physics_dt must be a number in [0.0001, 1] s"),
    "unknown plant": ('base = "paper-case1"\nplant = "bullet"', "plant must be one of mujoco, analytic, basilisk"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_scenario_files_are_refused_naming_the_problem(tmp_path, case):
    text, needle = BAD[case]
    p = write(tmp_path, text)
    with pytest.raises(ScenarioFileError, match=re.escape(needle)):
        scenario_from_toml(p)


def test_physics_step_from_a_file_reaches_the_plant(tmp_path):
    from testbed.run.parts import make_plant

    scn = scenario_from_toml(write(tmp_path, 'base = "paper-case1"\nphysics_dt = 0.05\ncontrol_dt = 0.5\n'))
    assert scn.physics_dt == 0.05 and get_scenario("paper-case1").physics_dt is None  # None: the model's own
    plant = make_plant(scn)
    assert plant.dt == 0.05 and plant.model.opt.timestep == 0.05
    assert make_plant(get_scenario("paper-case1")).dt == 0.01


def test_missing_and_binary_files(tmp_path):
    with pytest.raises(ScenarioFileError, match="does not exist"):
        scenario_from_toml(tmp_path / "nope.toml")
    p = tmp_path / "bin.toml"
    p.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ScenarioFileError, match="not a UTF-8 text file"):
        scenario_from_toml(p)
