"""Minimum-norm allocation and its error against the analytic value for a known axis error."""

import numpy as np
import pytest

from testbed.control.allocation import allocate, allocation_error, torque_map
from testbed.control.attitude import quat_from_rotation_vector
from testbed.geometry import axes_from_theta, nullspace_projector, quat_to_dcm
from tests.helpers import I_W, THETA_TRUE

G = axes_from_theta(THETA_TRUE)


@pytest.mark.parametrize("I_w", [I_W, np.array([1e-3, 2e-3, 1.5e-3, 0.8e-3])])
def test_allocation_is_exact_through_its_axes_and_minimum_norm(I_w):
    L = np.array([1e-3, -2e-3, 5e-4])
    u = allocate(L, G, I_w)
    assert np.allclose((G * I_w) @ u, -L, rtol=0, atol=1e-15)
    # No component along the null space: any other solution u + g is longer.
    assert np.allclose(nullspace_projector(G, np.asarray(I_w) / np.max(I_w)) @ u, 0.0, atol=1e-9)
    assert np.allclose(u, -np.linalg.pinv(G * I_w) @ L, rtol=1e-12)
    assert allocation_error(L, u, G, I_w) < 1e-13


@pytest.mark.parametrize("deg", [0.5, 1.0, 5.0, 41.0])
def test_allocation_error_of_rotated_axes_is_two_sin_half_angle(deg):
    """Axes all turned by R (delta about e): M = R^T, so a torque normal to e misses by 2 sin(delta / 2)
    (1.745 % per degree), one along e by nothing, and any torque by |(R^T - I) L| / |L|."""
    e = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    R = quat_to_dcm(quat_from_rotation_vector(np.radians(deg) * e))
    assert np.allclose(torque_map(G, R @ G, I_W), R.T, atol=1e-12)
    normal = np.cross(e, [0.0, 0.0, 1.0])
    u = allocate(normal, R @ G, I_W)
    assert allocation_error(normal, u, G, I_W) == pytest.approx(2 * np.sin(np.radians(deg) / 2), rel=1e-10)
    assert allocation_error(e, allocate(e, R @ G, I_W), G, I_W) < 1e-12
    L = np.array([0.3, -0.1, 0.7])
    assert allocation_error(L, allocate(L, R @ G, I_W), G, I_W) == pytest.approx(
        np.linalg.norm((R.T - np.eye(3)) @ L) / np.linalg.norm(L), rel=1e-10)
