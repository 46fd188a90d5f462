import numpy as np
import pytest

from estimators.consistency import chi2_band, nees


def random_spd(rng, d, condition):
    """A random SPD (d, d) matrix with eigenvalues spread log-uniformly over ``condition``."""
    Q, _ = np.linalg.qr(rng.normal(size=(d, d)))
    return (Q * np.logspace(0, np.log10(condition), d)) @ Q.T


@pytest.mark.parametrize("d, condition", [(1, 1.0), (3, 10.0), (12, 1e6)])
def test_nees_equals_the_direct_formula(d, condition):
    rng = np.random.default_rng(d)
    for _ in range(20):
        P = random_spd(rng, d, condition)
        x_true = rng.normal(size=d)
        x_hat = x_true + rng.multivariate_normal(np.zeros(d), P)
        e = x_hat - x_true
        assert nees(x_hat, x_true, P) == pytest.approx(e @ np.linalg.inv(P) @ e, rel=1e-9)


def test_nees_takes_round_off_asymmetry_as_the_symmetric_part():
    rng = np.random.default_rng(5)
    P = random_spd(rng, 12, 1e6)
    e = rng.normal(size=12)
    skew = rng.normal(size=(12, 12))
    P_round_off = P + 1e-9 * np.abs(P).max() * (skew - skew.T)
    assert nees(e, np.zeros(12), P_round_off) == pytest.approx(e @ np.linalg.solve(P, e), rel=1e-9)


def test_mean_nees_band_covers_95_percent_of_gaussian_trials():
    # 2000 trials of 10 runs each with correctly sized Gaussian errors: the band must hold the
    # mean NEES in 95 % of trials (binomial standard error 0.5 %), 2.5 % outside on each side.
    rng = np.random.default_rng(0)
    dof, n_runs, trials = 12, 10, 2000
    P = random_spd(rng, dof, 1e4)
    low, high = chi2_band(dof, n_runs)
    errors = rng.multivariate_normal(np.zeros(dof), P, size=(trials, n_runs))
    means = np.array([np.mean([nees(e, np.zeros(dof), P) for e in trial]) for trial in errors])
    assert np.mean((means >= low) & (means <= high)) == pytest.approx(0.95, abs=0.015)
    assert np.mean(means < low) == pytest.approx(0.025, abs=0.011)
    assert np.mean(means > high) == pytest.approx(0.025, abs=0.011)
    # A covariance half the true size is flagged.
    assert np.mean([nees(e, np.zeros(dof), P / 2) for e in errors[0]]) > high


def test_band_narrows_around_dof():
    bands = [chi2_band(12, n) for n in (1, 10, 100, 10000)]
    assert all(lo < 12 < hi for lo, hi in bands)
    widths = [hi - lo for lo, hi in bands]
    assert widths == sorted(widths, reverse=True)
    assert widths[-1] < 0.2


@pytest.mark.parametrize(
    "args, needle",
    [
        ((np.zeros(2), np.zeros(2), np.eye(3)), "P"),
        ((np.zeros(2), np.zeros(3), np.eye(2)), "x_true"),
        ((np.zeros((2, 2)), np.zeros(2), np.eye(2)), "x_hat"),
        ((np.zeros(2), np.zeros(2), np.diag([1.0, -1.0])), "positive definite"),
        ((np.zeros(2), np.zeros(2), np.array([[1.0, 1e-5], [0.0, 1.0]])), "symmetric"),
        ((np.array([np.nan, 0.0]), np.zeros(2), np.eye(2)), "x_hat"),
    ],
)
def test_nees_refuses_bad_arguments(args, needle):
    with pytest.raises(ValueError, match=needle):
        nees(*args)


@pytest.mark.parametrize(
    "kwargs, needle",
    [({"dof": 0}, "dof"), ({"dof": 2.5}, "dof"), ({"n_runs": 0}, "n_runs"), ({"level": 1.0}, "level"),
     ({"level": 0.0}, "level")],
)
def test_band_refuses_bad_arguments(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        chi2_band(**{"dof": 12, "n_runs": 10, **kwargs})
