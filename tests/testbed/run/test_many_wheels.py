"""n >= 4 wheels for real: the nominal command, the planners, the recording and the figures
with 5 and 6 wheels."""

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from testbed.cli import main
from testbed.config import get_scenario
from testbed.config.spacecraft import PAPER, PAPER_AXES
from testbed.geometry import nullspace_projector
from testbed.physics.mujoco_plant import MujocoPlant
from testbed.physics.nominal import paper_nominal
from testbed.recording import read_recording
from testbed.run import run
from tests.helpers import toml_value

#: The paper's four axes plus one or two more, the extra ones off every plane of the first four.
AXES = {5: PAPER_AXES + ((0.5773, 0.5773, 0.5773),), 6: PAPER_AXES + ((0.5773, 0.5773, 0.5773), (-0.6, 0.3, 0.74))}


def scenario(base: str, n: int, duration: float):
    scn = get_scenario(base)
    axes = AXES[n]
    nu0 = None if scn.nu0 is None else scn.nu0 + (5.0,) * (n - 4)
    return scn.replace(duration=duration, nu0=nu0,
                       spacecraft=dataclasses.replace(scn.spacecraft, spin_axes_B=axes, wheel_positions_B=None),
                       estimator=dataclasses.replace(scn.estimator, theta0=scn.estimator.theta0 + axes[4:]))


def test_nominal_command_is_the_papers_on_wheels_2_and_3_and_zero_on_added_wheels():
    for t in np.linspace(0.0, 5000.0, 41):
        paper = np.array([0.0, np.sin(0.05 * t + np.pi / 2), np.sin(0.01 * t + np.pi / 4), 0.0])  # Section 4
        assert np.array_equal(paper_nominal(t), paper)
        for n in (5, 6, 8):
            D = paper_nominal(t, n)
            assert D.shape == (n,) and np.array_equal(D[:4], paper) and not D[4:].any()
    with pytest.raises(ValueError, match="n >= 4 wheels"):
        paper_nominal(0.0, 3)


@pytest.mark.parametrize("n", [5, 6])
def test_null_motion_of_the_true_axes_leaves_the_bus_still(n):
    cfg = dataclasses.replace(PAPER, spin_axes_B=AXES[n], wheel_positions_B=None)
    plant = MujocoPlant(cfg)
    Gamma = nullspace_projector(plant.G_B)
    excitation = np.linspace(-0.8, 0.8, n)
    for _ in range(20):
        state = plant.step(-Gamma @ excitation, 1.0)
    assert np.abs(state.nu).max() > 0.3  # the wheels turned
    assert np.abs(state.omega_BN_B).max() < 1e-14  # and the bus did not (eq. 5: Gamma projects into the null space)


@pytest.mark.parametrize("n", [5, 6])
@pytest.mark.parametrize("base", ["paper-case2", "paper-case3", "tumble-unknown-H"])
def test_n_wheel_runs_complete_and_conserve_momentum(base, n):
    scn = scenario(base, n, 6.0)
    r = run(scn)
    s, S = r.summary, r.series
    assert s.status == "completed" and len(s.axis_error_deg) == n and np.all(np.isfinite(S.theta_hat))
    assert S.nu.shape == (7, n) and S.n.shape == (6, n) and s.max_excitation_norm > 0
    # Eq. (1) in N: the total momentum C(q) (J omega + I_w G nu) keeps its initial value.
    G, J, I_w = scn.spacecraft.G_B, scn.spacecraft.J_B_array, scn.spacecraft.I_w
    H_N = Rotation.from_quat(S.q_BN, scalar_first=True).apply(S.omega_BN_B @ J.T + I_w * S.nu @ G.T)
    scale = max(np.linalg.norm(H_N[0]), I_w * np.abs(S.nu).max())
    assert np.abs(H_N - H_N[0]).max() <= 1e-9 * scale


def test_cli_runs_a_six_wheel_scenario_file_with_figures(tmp_path):
    path = tmp_path / "six.toml"
    theta0 = get_scenario("paper-case3").estimator.theta0 + AXES[6][4:]
    path.write_text(f'base = "paper-case3"\n[wheels]\naxes = {toml_value(AXES[6])}\n'
                    f"[estimator]\ntheta0 = {toml_value(theta0)}\n")
    out = tmp_path / "six.rrd"
    assert main(["run", str(path), "--duration", "4", "--out", str(out), "--figures", str(tmp_path / "fig")]) == 0
    rec = read_recording(out)
    assert rec.scalars["telemetry/nu"][1].shape == (5, 6) and rec.scalars["excitation/n"][1].shape == (4, 6)
    assert {p.name for p in (tmp_path / "fig").iterdir()} >= {"six_wheel_rates.png", "six_excitation.png"}
