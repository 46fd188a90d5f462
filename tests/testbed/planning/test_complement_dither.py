"""The complement dither: its look-ahead interval, its bus-rate limit in closed loop, its momentum."""

import numpy as np
import pytest

from testbed.config import get_scenario
from testbed.geometry import axes_from_theta, nullspace_projector
from testbed.physics.nominal import paper_nominal
from testbed.planning import ComplementDither, NoExcitation
from testbed.planning.complement_dither import feasible_step
from testbed.run import run
from testbed.run.parts import make_planner, noise_covariance


def reachable_brute_force(b, c, max_change, limit, grid):
    """Which starting moves x on ``grid`` have a path y_1 = x, |y_{j+1} - y_j| <= max_change,
    keeping every |b_j + y_j c| <= limit: dynamic programming on the grid, last instant first."""
    ok_at = np.linalg.norm(b[:, None, :] + grid[None, :, None] * c, axis=2) <= limit  # (m, grid)
    feasible = ok_at[-1]
    for j in range(len(b) - 2, -1, -1):
        ahead = grid[feasible]
        near = (np.abs(grid[:, None] - ahead[None, :]) <= max_change).any(axis=1) if ahead.size else False
        feasible = ok_at[j] & near
    return feasible


@pytest.mark.parametrize("seed", range(6))
def test_feasible_step_agrees_with_dynamic_programming(seed):
    rng = np.random.default_rng(seed)
    m, limit, max_change = 8, 1.0, 0.4
    c = rng.normal(size=3)
    c /= np.linalg.norm(c)
    # Bus rates that drift across the limit along c, with a component the dither cannot reach.
    b = np.outer(np.linspace(-1.5, 1.5, m) * rng.choice([-1, 1]), c) + 0.3 * rng.normal(size=3)
    grid = np.linspace(-6, 6, 4801)
    feasible = reachable_brute_force(b, c, max_change, limit, grid)
    low, high = feasible_step(b, c, max_change, limit)
    assert feasible.any()  # the cases are built to be solvable
    tol = (m + 1) * (grid[1] - grid[0])  # the grid's path can lose half a cell per step
    inside = (grid > low + tol) & (grid < high - tol)
    outside = (grid < low - tol) | (grid > high + tol)
    assert feasible[inside].all() and not feasible[outside].any()


def test_feasible_step_keeps_the_later_instants_when_one_cannot_be_met():
    c = np.array([1.0, 0.0, 0.0])
    # Instant 2 is over the limit whatever y is (its y-component alone exceeds it); instant 3 asks y >= 2.
    b = np.array([[0.0, 0.0, 0.0], [0.0, 1.5, 0.0], [-3.0, 0.0, 0.0]])
    low, high = feasible_step(b, c, max_change=1.0, limit=1.0)
    assert low <= high
    # y_2 = 0 is the best instant 2 can have; instant 3 (y_3 in [2, 4]) is then out of reach
    # from it, so the path keeps the point of instant 3's widened interval nearest to it: 1.
    assert (low, high) == pytest.approx((0.0, 1.0))


def test_dither_keeps_the_bus_rate_within_its_limit_in_closed_loop():
    """Exact axes, H = 0: the bus rate is -J^-1 I_w G nu (momentum conservation), independent
    of the dither's own prediction. D scaled so that it alone comes within 5 % of the limit."""
    scn = get_scenario("case3-best")
    theta = np.array(scn.spacecraft.spin_axes_B, dtype=float).ravel()
    G = axes_from_theta(theta)
    I_w = scn.spacecraft.I_w
    J = np.array(scn.spacecraft.J_B, dtype=float)
    limit = 0.019
    scale = 1.07  # D(t) of the paper turns this bus at up to 0.0170 rad/s over 3000 s
    dither = ComplementDither(NoExcitation(), J, I_w, 1.0, lambda t: scale * paper_nominal(t), max_bus_rate=limit,
                              period=2000.0, max_accel=0.2, start=100.0)
    bus_rate = lambda nu: -np.linalg.solve(J, I_w * G @ nu)
    nu, worst, worst_D_only, coordinate = np.zeros(4), 0.0, 0.0, []
    nu_D = np.zeros(4)
    for k in range(3000):
        t = float(k)
        D = scale * paper_nominal(t)
        nu = nu + (D - dither.plan(t, theta, None, nu, D)) * 1.0
        nu_D = nu_D + D
        worst = max(worst, np.linalg.norm(bus_rate(nu)))
        worst_D_only = max(worst_D_only, np.linalg.norm(bus_rate(nu_D)))
        if dither.last_direction_ is not None:
            coordinate.append(dither.last_direction_ @ dither.nu_dither_)
    assert 0.95 * limit < worst_D_only < limit
    assert worst <= limit * (1 + 1e-9)
    # ... and it still excites: its coordinate swings over tens of rad/s both ways.
    assert max(coordinate) > 20.0 and min(coordinate) < -20.0
    # The dither leaves the null space (it is the point), and is orthogonal to it at its start.
    assert abs(nullspace_projector(G) @ dither.last_direction_ @ dither.last_direction_) < 1e-9


def prediction_errors(scn, told=True):
    """|predicted - true| bus rate (k,) [rad/s] at each sample the dither predicted, and the run's series;
    ``told=False`` undoes what the loop tells the dither of the momentum (the vacuum's H = 0)."""
    planner = make_planner(scn, noise_covariance(scn))
    predicted, plan = {}, planner.plan

    def recording_plan(t, *args):
        if not told:
            planner.momentum_B = None
        n = plan(t, *args)
        if planner.last_predicted_bus_rate_ is not None and t >= planner.start:
            predicted[int(round(t / scn.control_dt)) + 1] = planner.last_predicted_bus_rate_.copy()
        return n

    planner.plan = recording_plan
    S = run(scn, planner=planner).series
    ks = np.array(sorted(predicted))
    return np.linalg.norm(np.array([predicted[k] for k in ks]) - S.omega_BN_B[ks], axis=1), S


def test_prediction_matches_the_mujoco_truth():
    """On the MuJoCo truth with the estimated axes, the dither's predicted bus rate is the next
    sample's within 5e-4 rad/s, and the truth stays within the paper's 0.02 rad/s."""
    error, S = prediction_errors(get_scenario("case3-best").replace(duration=1200.0))
    assert len(error) > 600 and error.max() < 5e-4
    assert np.linalg.norm(S.omega_BN_B, axis=1).max() < 0.02


def test_prediction_with_momentum_takes_the_filter_momentum():
    """From a slow spin (H != 0, known): the loop tells the dither the total momentum, and its
    predicted bus rate is the next sample's within 5e-4 rad/s; told nothing (H = 0 assumed) it
    misses by about |J^-1 H| = 0.005 rad/s."""
    scn = get_scenario("case3-best").replace(duration=700.0, omega0_BN_B=(0.0, 0.0, 0.005))
    told, blind = prediction_errors(scn)[0].max(), prediction_errors(scn, told=False)[0].max()
    assert told < 5e-4 < 3e-3 < blind, (told, blind)


class ConstantNullMotion:
    """An inner planner that always asks for the same excitation."""

    in_null_space = True

    def __init__(self, n):
        self.n = np.asarray(n, dtype=float)

    def reset(self):
        pass

    def excitation_weight(self, t):
        return None

    def plan(self, t, theta_hat, P, nu, D):
        return self.n


def test_max_norm_scales_the_null_part_and_leaves_the_dither_alone():
    scn = get_scenario("case3-best")
    theta = np.array(scn.spacecraft.spin_axes_B, dtype=float).ravel()
    G = axes_from_theta(theta)
    Gamma = nullspace_projector(G)
    J = np.array(scn.spacecraft.J_B, dtype=float)
    inner = ConstantNullMotion(2.0 * Gamma[:, 0] / np.linalg.norm(Gamma[:, 0]))  # |n| = 2, in the null space
    dither = ComplementDither(inner, J, scn.spacecraft.I_w, 1.0, lambda t: paper_nominal(t), max_bus_rate=0.019,
                              start=0.0, max_norm=0.3)
    nu, before = np.zeros(4), np.zeros(4)
    for k in range(200):
        out = dither.plan(float(k), theta, None, nu, paper_nominal(float(k)))
        a = dither.nu_dither_ - before  # the dither's own move over the 1 s step
        before = dither.nu_dither_.copy()
        null = out + a  # what is left of the inner planner's excitation
        assert np.linalg.norm(out) <= 0.3 * (1 + 1e-12)
        assert np.linalg.norm(null) < 2.0 and abs(null @ inner.n) == pytest.approx(2.0 * np.linalg.norm(null), rel=1e-9)
        nu = nu + paper_nominal(float(k)) - out
    assert np.linalg.norm(a) > 0.01  # the dither was moving throughout
    with pytest.raises(ValueError, match="max_norm must exceed max_accel"):
        ComplementDither(inner, J, scn.spacecraft.I_w, 1.0, paper_nominal, max_accel=0.2, max_norm=0.2)
