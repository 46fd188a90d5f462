import numpy as np
import pytest

from testbed.physics.plant import PlantState
from testbed.config import SensorConfig
from testbed.geometry import quat_mul
from testbed.physics.sensors import Sensors


def state():
    return PlantState(0.0, np.array([0.01, -0.02, 0.005]), np.array([10.0, 20.0, -30.0, 0.0]),
                      np.array([1.0, 0, 0, 0]), np.zeros(3))


def test_noise_statistics_match_configuration():
    cfg = SensorConfig(sigma_gyro=5e-4, sigma_wheel=2.0, sigma_attitude=1e-4)
    sensors = Sensors(cfg, np.random.default_rng(1))
    s = state()
    m = [sensors.measure(s) for _ in range(4000)]
    dw = np.array([x.omega_BN_B for x in m]) - s.omega_BN_B
    dnu = np.array([x.nu for x in m]) - s.nu
    # standard error of a sample std from 4000 draws is ~1.1%: allow 5%
    assert np.allclose(dw.std(axis=0), 5e-4, rtol=0.05) and np.allclose(dw.mean(axis=0), 0, atol=5 * 5e-4 / 63)
    assert np.allclose(dnu.std(axis=0), 2.0, rtol=0.05)
    angles = np.array([2 * np.arccos(min(1.0, abs(x.q_BN[0]))) for x in m])
    # |dphi| of a 3-D Gaussian has rms sqrt(3) sigma
    assert np.sqrt(np.mean(angles**2)) == pytest.approx(np.sqrt(3) * 1e-4, rel=0.05)
    assert all(np.isclose(np.linalg.norm(x.q_BN), 1.0, atol=1e-15) for x in m)


def test_same_seed_same_bits_and_different_seed_differs():
    s = state()
    a = [Sensors(SensorConfig(), np.random.default_rng(7)).measure(s) for _ in range(2)]
    assert np.array_equal(a[0].nu, a[1].nu) and np.array_equal(a[0].omega_BN_B, a[1].omega_BN_B)
    b = Sensors(SensorConfig(), np.random.default_rng(8)).measure(s)
    assert not np.array_equal(a[0].nu, b.nu)


@pytest.mark.parametrize("sigma_attitude", [0.0, 1e-3])
def test_noise_is_drawn_gyro_wheels_attitude_then_dropout(sigma_attitude):
    # The noise history of a seed, spelled out: three normal draws in that order, then the dropout.
    cfg = SensorConfig(sigma_gyro=5e-4, sigma_wheel=2.0, sigma_attitude=sigma_attitude, dropout_probability=0.3)
    s = state()
    sensors, rng = Sensors(cfg, np.random.default_rng(9)), np.random.default_rng(9)
    for _ in range(5):
        m = sensors.measure(s)
        gyro, wheels, dphi = rng.standard_normal(3), rng.standard_normal(4), sigma_attitude * rng.standard_normal(3)
        assert np.array_equal(m.omega_BN_B, s.omega_BN_B + 5e-4 * gyro)
        assert np.array_equal(m.nu, s.nu + 2.0 * wheels)
        assert m.valid == (rng.random() >= 0.3)
        angle = np.linalg.norm(dphi)
        expected = quat_mul(s.q_BN, np.concatenate([[np.cos(angle / 2)], np.sinc(angle / 2 / np.pi) * dphi / 2]))
        np.testing.assert_array_equal(m.q_BN, expected)


@pytest.mark.parametrize("field", ["sigma_gyro", "sigma_wheel", "sigma_attitude"])
@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), "2"])
def test_bad_noise_levels_refused(field, bad):
    with pytest.raises(ValueError, match=rf"\[sensors\] {field} must be a number in \[0, "):
        SensorConfig(**{field: bad})
