import numpy as np
import pytest

from estimators.consistency import chi2_band
from estimators.rate_filter import WheelRateFilter

SIGMA_WHEEL = 2.0  # tachometer noise of the paper [rad/s]
N_WHEELS = 4


def wheel_history(rng, k, dt, drive_error, nu0):
    """Commands u (k, n) [rad/s^2] and true rates nu (k+1, n) from nu0 with nu_{j+1} = nu_j + (u_j + e_j) dt.

    ``drive_error(nu)`` returns the drive's error e_j (n,) [rad/s^2] at rate nu.
    """
    t = np.arange(k) * dt
    u = 0.8 * np.sin(np.outer(t, [0.011, 0.017, 0.023, 0.031]) + np.array([0.0, 1.0, 2.0, 3.0]))
    nu = np.empty((k + 1, N_WHEELS))
    nu[0] = nu0
    for j in range(k):
        nu[j + 1] = nu[j] + (u[j] + drive_error(nu[j])) * dt
    return u, nu


def run_filter(f, u, nu_meas, dt, keep=None):
    """Tachometer sample j then command j, for every j: lists of the k+1 estimates ``nu_hat_`` and ``P_nu_``.

    ``keep`` (k+1,) bool: which samples reach the filter (False: a dropout).
    """
    nus, Ps = [], []
    for j in range(len(nu_meas)):
        if keep is None or keep[j]:
            f.update(nu_meas[j])
        nus.append(f.nu_hat_)
        Ps.append(f.P_nu_)
        if j < len(u):
            f.predict(u[j], dt[j])
    return nus, Ps


def test_without_drive_noise_it_is_the_integral_of_commands_plus_the_mean_offset():
    rng = np.random.default_rng(0)
    k = 400
    dt = rng.uniform(0.5, 2.0, k)  # uneven command durations
    u = rng.normal(0.0, 1.0, (k, N_WHEELS))
    S = np.vstack([np.zeros(N_WHEELS), np.cumsum(u * dt[:, None], axis=0)])  # integral of the commands
    nu_meas = 250.0 + S + SIGMA_WHEEL * rng.standard_normal((k + 1, N_WHEELS))
    keep = rng.random(k + 1) > 0.1
    keep[:3] = False  # no sample at the start: predictions before the first one change nothing
    nus, Ps = run_filter(WheelRateFilter(N_WHEELS, SIGMA_WHEEL, 0.0), u, nu_meas, dt, keep)
    count = np.cumsum(keep)
    offset_sum = np.cumsum(np.where(keep[:, None], nu_meas - S, 0.0), axis=0)
    for j in range(k + 1):
        if count[j] == 0:
            assert nus[j] is None and Ps[j] is None
            continue
        np.testing.assert_allclose(nus[j], S[j] + offset_sum[j] / count[j], rtol=0, atol=1e-9)
        np.testing.assert_allclose(Ps[j], SIGMA_WHEEL**2 / count[j] * np.eye(N_WHEELS), rtol=0, atol=1e-12)


def test_without_drive_noise_a_prior_is_information_weighted_with_the_offsets():
    rng = np.random.default_rng(1)
    k = 200
    dt = np.full(k, 0.5)
    u = rng.normal(0.0, 1.0, (k, N_WHEELS))
    S = np.vstack([np.zeros(N_WHEELS), np.cumsum(u * dt[:, None], axis=0)])
    sigma = np.array([1.0, 2.0, 3.0, 0.5])  # per-wheel tachometer noise
    nu_meas = -120.0 + S + sigma * rng.standard_normal((k + 1, N_WHEELS))
    A = rng.normal(size=(N_WHEELS, N_WHEELS))
    P0 = A @ A.T + np.eye(N_WHEELS)  # correlated prior
    nu0 = rng.normal(-120.0, 1.0, N_WHEELS)
    nus, Ps = map(np.array, run_filter(WheelRateFilter(N_WHEELS, sigma, 0.0, nu0, P0), u, nu_meas, dt))
    # Batch posterior of the constant offset c = nu - S from the prior and every sample so far.
    R_inv = np.diag(1.0 / sigma**2)
    info, b = np.linalg.inv(P0), np.linalg.solve(P0, nu0)
    for j in range(k + 1):
        info = info + R_inv
        b = b + R_inv @ (nu_meas[j] - S[j])
        P = np.linalg.inv(info)
        np.testing.assert_allclose(nus[j], S[j] + P @ b, rtol=0, atol=1e-9)
        np.testing.assert_allclose(Ps[j], P, rtol=0, atol=1e-12)


def test_consistent_when_the_drive_error_is_the_modelled_random_walk():
    # Achieved mean acceleration = command + white error of sigma_drive: the filter's model is
    # exact, so the error is N(0, P_nu): per wheel inside 3 sigma at 99.73 % of samples, and
    # the NEES at the last sample of independent runs has mean n (chi2 band).
    sigma_drive, dt, k, runs = 0.05, 1.0, 200, 100
    rng = np.random.default_rng(2)
    inside, nees_end, nees_all = [], [], []

    def white(nu):
        return sigma_drive * rng.standard_normal(N_WHEELS)

    for _ in range(runs):
        u, nu = wheel_history(rng, k, dt, white, rng.uniform(-300.0, 300.0, N_WHEELS))
        nu_meas = nu + SIGMA_WHEEL * rng.standard_normal(nu.shape)
        f = WheelRateFilter(N_WHEELS, SIGMA_WHEEL, sigma_drive)
        nus, Ps = map(np.array, run_filter(f, u, nu_meas, np.full(k, dt)))
        err = nus - nu
        inside.append(np.abs(err) <= 3.0 * np.sqrt(np.diagonal(Ps, axis1=1, axis2=2)))
        nees = np.einsum("ki,kij,kj->k", err, np.linalg.inv(Ps), err)
        nees_end.append(nees[-1])
        nees_all.append(nees)
    coverage = np.mean(inside)
    low, high = chi2_band(N_WHEELS, runs, level=0.99)
    assert coverage >= 0.99, coverage
    assert low <= np.mean(nees_end) <= high, (np.mean(nees_end), low, high)
    # Over every sample (correlated in time, so no chi2 band): within 10 % of n.
    assert abs(np.mean(nees_all) / N_WHEELS - 1.0) < 0.1, np.mean(nees_all)


def friction_history(seed, k, dt, b):
    """Wheels kept away from 0 rad/s against Coulomb friction of size b [rad/s^2]: a persistent drive error."""
    rng = np.random.default_rng(seed)
    nu0 = rng.choice([-1.0, 1.0], N_WHEELS) * rng.uniform(150.0, 300.0, N_WHEELS)
    u, nu = wheel_history(rng, k, dt, lambda nu: -b * np.sign(nu), nu0)
    assert np.all(np.abs(nu) > 50.0)  # the friction never changes sign
    return rng, u, nu


def test_persistent_drive_error_lags_by_the_documented_amount():
    # Exact tachometers (the filter still assumes sigma_wheel): the error is the deterministic
    # response to friction alone, which settles at the steady-state lag (1 - K) b dt / K.
    b, dt, k, sigma_drive = 2e-3, 1.0, 1500, 0.025
    _, u, nu = friction_history(4, k, dt, b)
    nus, _ = map(np.array, run_filter(WheelRateFilter(N_WHEELS, SIGMA_WHEEL, sigma_drive), u, nu, np.full(k, dt)))
    q, r = (sigma_drive * dt) ** 2, SIGMA_WHEEL**2
    M = (q + np.sqrt(q**2 + 4 * q * r)) / 2  # steady prior variance: M = q + M r / (M + r)
    K = M / (M + r)
    lag = np.sign(nu[-1]) * (nus[-1] - nu[-1])
    np.testing.assert_allclose(lag, (1 - K) * b * dt / K, rtol=1e-6)
    np.testing.assert_allclose(lag, b * SIGMA_WHEEL / sigma_drive, rtol=0.02)  # the module docstring's approximation


@pytest.mark.parametrize("rule, consistent", [("persistent", True), ("naive", False)])
def test_friction_needs_sigma_drive_from_the_persistent_error_rule(rule, consistent):
    # The rule sigma_drive = (2 b^2 sigma_wheel / dt)^(1/3) makes the lag's share of the
    # normalized error squared 1/2 per wheel, the tachometer noise's ~1/2: mean NEES ~ n,
    # asserted within [n/2, 3n/2] (one history, correlated in time). sigma_drive = b (the
    # error's size taken as a white RMS) lags by sigma_wheel, ~30 standard deviations.
    b, dt, k = 2e-3, 1.0, 1500
    sigma_drive = (2 * b**2 * SIGMA_WHEEL / dt) ** (1 / 3) if rule == "persistent" else b
    rng, u, nu = friction_history(3, k, dt, b)
    nu_meas = nu + SIGMA_WHEEL * rng.standard_normal(nu.shape)
    nus, Ps = map(np.array, run_filter(WheelRateFilter(N_WHEELS, SIGMA_WHEEL, sigma_drive), u, nu_meas, np.full(k, dt)))
    err = nus - nu
    coverage = np.mean(np.abs(err) <= 3.0 * np.sqrt(np.diagonal(Ps, axis1=1, axis2=2)))
    mean_nees = np.mean(np.einsum("ki,kij,kj->k", err, np.linalg.inv(Ps), err))
    if consistent:
        assert coverage >= 0.99, coverage
        assert 0.5 * N_WHEELS <= mean_nees <= 1.5 * N_WHEELS, mean_nees
    else:
        assert coverage < 0.5, coverage
        assert mean_nees > 10 * N_WHEELS, mean_nees


def test_state_is_not_aliased():
    f = WheelRateFilter(2, 1.0, 0.1, np.zeros(2), np.eye(2))
    f.nu_hat_[:] = 5.0
    f.P_nu_[:] = 5.0
    np.testing.assert_array_equal(f.nu_hat_, np.zeros(2))
    np.testing.assert_array_equal(f.P_nu_, np.eye(2))
    f.predict([1.0, 2.0], 0.5)
    np.testing.assert_allclose(f.nu_hat_, [0.5, 1.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(f.P_nu_, (1.0 + 0.05**2) * np.eye(2), rtol=0, atol=1e-15)
    assert f.n_updates_ == 0


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"n_wheels": 0}, "n_wheels"),
        ({"n_wheels": 2.0}, "n_wheels"),
        ({"sigma_wheel": 0.0}, "sigma_wheel"),
        ({"sigma_wheel": [1.0, 2.0]}, "sigma_wheel"),
        ({"sigma_drive": -1.0}, "sigma_drive"),
        ({"sigma_drive": np.nan}, "sigma_drive"),
        ({"nu0": np.zeros(3)}, "nu0"),
        ({"nu0": np.zeros(3), "P0": np.eye(3)}, "nu0"),
        ({"nu0": np.zeros(4), "P0": -np.eye(4)}, "P0"),
    ],
)
def test_refuses_bad_arguments(kwargs, needle):
    args = {"n_wheels": 4, "sigma_wheel": 2.0, "sigma_drive": 0.0, **kwargs}
    with pytest.raises(ValueError, match=needle):
        WheelRateFilter(**args)


@pytest.mark.parametrize(
    "call, needle",
    [
        (lambda f: f.predict(np.zeros(3), 1.0), "u"),
        (lambda f: f.predict(np.full(4, np.inf), 1.0), "u"),
        (lambda f: f.predict(np.zeros(4), 0.0), "dt"),
        (lambda f: f.update(np.zeros(5)), "nu_meas"),
        (lambda f: f.update([0.0, np.nan, 0.0, 0.0]), "nu_meas"),
    ],
)
def test_refuses_bad_inputs(call, needle):
    with pytest.raises(ValueError, match=needle):
        call(WheelRateFilter(4, 2.0, 0.0))
