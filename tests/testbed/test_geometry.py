import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from testbed.geometry import (PROJECTOR_CLOSED_FORM_MIN, axes_from_theta, axis_angles_deg, check_wheel_set,
                              inertia_problem, null_vector, nullspace_projector, quat_angle, quat_mul, quat_to_dcm,
                              theta_from_axes, triangle_problem, unit_axes)

finite = st.floats(-1, 1, allow_nan=False)


@settings(max_examples=50, deadline=None)
@given(arrays(float, (3, 5), elements=finite))
def test_projector_is_symmetric_idempotent_and_annihilated(G):
    if np.linalg.svd(G, compute_uv=False)[2] < 1e-3:
        return  # axes must span R^3 for a 1..n-3 dimensional null space
    Gam = nullspace_projector(G)
    assert np.allclose(G @ Gam, 0, atol=1e-10)
    assert np.allclose(Gam @ Gam, Gam, atol=1e-10)
    assert np.allclose(Gam, Gam.T, atol=1e-12)
    assert np.isclose(np.trace(Gam), 2.0)  # rank n - 3


def pinv_projector(A):
    """The reference: I - pinv(A) A from NumPy's SVD."""
    return np.eye(A.shape[1]) - np.linalg.pinv(A) @ A


@pytest.mark.parametrize("n", [4, 5, 6])
@pytest.mark.parametrize("per_wheel", [False, True])
def test_closed_form_projector_matches_the_pseudo_inverse(n, per_wheel):
    rng = np.random.default_rng(17 + n)
    worst, closed = 0.0, 0
    for _ in range(200):
        G = unit_axes(rng.normal(size=(3, n)))
        scale = rng.uniform(0.2, 1.0, n) if per_wheel else 1.0
        A = G * scale if per_wheel else G
        Gamma, reference = nullspace_projector(G, scale), pinv_projector(A)
        s = np.linalg.svd(A, compute_uv=False)
        if 2 * np.prod(s) / np.sum(s**2) ** 1.5 > PROJECTOR_CLOSED_FORM_MIN:  # the closed form's domain
            closed += 1
            worst = max(worst, np.abs(Gamma - reference).max())
            assert np.array_equal(Gamma, Gamma.T)
            assert np.abs(A @ Gamma).max() < 1e-13
        else:
            assert np.array_equal(Gamma, reference)
    assert worst <= 1e-12 and closed >= 190


def test_null_vector_is_the_generalised_cross_product():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(3, 4))
    g = null_vector(A)
    np.testing.assert_allclose(A @ g, 0.0, atol=1e-14)
    assert np.isclose(g @ g, np.linalg.det(A @ A.T), rtol=1e-13)  # Cauchy-Binet
    for i in range(4):  # g_i = (-1)^i det(A without column i)
        assert np.isclose(g[i], (-1) ** i * np.linalg.det(np.delete(A, i, axis=1)), rtol=1e-13)
    assert np.abs(null_vector(A[:, [0, 1, 0, 1]])).max() < 1e-14  # rank 2: every minor vanishes (round-off)


@pytest.mark.parametrize("n", [4, 5])
def test_nearly_coplanar_axes_fall_back_to_the_pseudo_inverse(n):
    rng = np.random.default_rng(5)
    G = unit_axes(rng.normal(size=(3, n)))
    for tilt in (0.1 * PROJECTOR_CLOSED_FORM_MIN, 1e-9, 0.0):  # below the closed form's margin
        G_flat = G.copy()
        G_flat[2] *= tilt
        assert np.array_equal(nullspace_projector(G_flat), pinv_projector(G_flat))
    with pytest.raises(np.linalg.LinAlgError):  # NaN: the pseudo-inverse's SVD refuses it, as before
        nullspace_projector(np.full((3, n), np.nan))


def test_theta_round_trip_and_order():
    G = np.arange(12.0).reshape(4, 3).T  # columns a_i = (3i, 3i+1, 3i+2)
    theta = theta_from_axes(G)
    assert np.array_equal(theta, np.arange(12.0))  # [a1; a2; a3; a4]
    assert np.array_equal(axes_from_theta(theta), G)


@pytest.mark.parametrize("axes, match", [
    (np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]]).T, "at least 4"),
    (np.array([[1, 0, 0], [0, 1, 0], [1, 1, 0], [1, -1, 0]]).T, "span"),  # coplanar
    (np.array([[1, 0, 0], [2, 0, 0], [-1, 0, 0], [3, 0, 0]]).T, "span"),  # parallel
    (np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 0]]).T, "zero length"),
    (np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [np.nan, 0, 0]]).T, "NaN"),
])
def test_degenerate_wheel_sets_refused(axes, match):
    with pytest.raises(ValueError, match=match):
        check_wheel_set(axes)


def test_inertia_checks():
    assert inertia_problem(np.diag([10.0, 20, 60])) is None
    assert "triangle" in triangle_problem(np.diag([10.0, 20, 60]))
    assert triangle_problem(np.diag([30.0, 40, 60])) is None
    assert "positive" in inertia_problem(np.diag([-1.0, 20, 60]))
    assert "symmetric" in inertia_problem(np.array([[1.0, 0.1, 0], [0, 1, 0], [0, 0, 1]]))


def test_quaternion_helpers_against_rotation_matrices():
    rng = np.random.default_rng(0)
    p, q = rng.normal(size=4), rng.normal(size=4)
    p, q = p / np.linalg.norm(p), q / np.linalg.norm(q)
    assert np.allclose(quat_to_dcm(quat_mul(p, q)), quat_to_dcm(p) @ quat_to_dcm(q), atol=1e-14)
    assert np.allclose(quat_to_dcm(p) @ quat_to_dcm(p).T, np.eye(3), atol=1e-14)
    # A rotation by a tiny angle about z is resolved to full precision.
    a = 1e-11
    assert quat_angle(np.array([1.0, 0, 0, 0]), np.array([np.cos(a / 2), 0, 0, np.sin(a / 2)])) == pytest.approx(a, rel=1e-9)
    assert quat_angle(p, -p) == pytest.approx(0.0, abs=1e-15)  # double cover


def test_axis_angles():
    G = unit_axes(np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]]).T)
    tilted = G.copy()
    tilted[:, 0] = [np.cos(0.01), np.sin(0.01), 0]
    ang = axis_angles_deg(3.0 * tilted, G)  # scale does not matter
    assert ang[0] == pytest.approx(np.degrees(0.01), rel=1e-12)
    assert np.allclose(ang[1:], 0, atol=1e-12)


def test_axis_angles_of_a_stack_equal_the_angles_of_each():
    rng = np.random.default_rng(4)
    G = rng.normal(size=(3, 5))
    stack = rng.normal(size=(40, 3, 5))
    np.testing.assert_array_equal(axis_angles_deg(stack, G), np.array([axis_angles_deg(g, G) for g in stack]))


def test_quats_to_dcm_is_quat_to_dcm_row_by_row_bit_for_bit():
    from testbed.geometry import quat_to_dcm, quats_to_dcm

    q = np.random.default_rng(3).normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    C = quats_to_dcm(q)
    assert C.shape == (50, 3, 3)
    for row, C_row in zip(q, C):
        np.testing.assert_array_equal(C_row, quat_to_dcm(row))
