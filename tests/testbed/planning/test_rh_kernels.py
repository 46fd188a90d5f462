"""The NumPy line kernel against the compiled one, and how testbed.planning.rh_line chooses between them."""

import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

from testbed.config import get_scenario
from testbed.planning import _rh_line_numpy, rh_line
from testbed.planning.rh_line import solve_newton
from testbed.run import run
from tests.testbed.planning.test_rh_line import A, KRON, call_step, line_case, rel, step_case

try:
    from testbed.planning import _rh_line as compiled
except ImportError:  # an install without a C compiler: only the NumPy kernel
    compiled = None
KERNELS = {"c": compiled, "numpy": _rh_line_numpy}
needs_compiled = pytest.mark.skipif(compiled is None, reason="the C kernel was not built")


@pytest.fixture(autouse=True)
def restore_kernel(monkeypatch):
    monkeypatch.setattr(rh_line, "kernel", rh_line.kernel)


@needs_compiled
@pytest.mark.parametrize("seed", [20, 21, 22])
def test_numpy_kernel_equals_the_compiled_one(seed):
    """Cost, gradient and Hessian to 1e-12, and solves and plans (warm and cold) to 1e-9 relative."""
    P, basis, b, E, line = line_case(seed, N=12, B=4, rho=0.2)
    values = {}
    for name, module in KERNELS.items():
        rh_line.kernel = module
        warm = np.random.default_rng(seed).normal(0.0, 0.5, (12, 4))
        c, G = KRON.fit(P)
        nu, D = b[0], np.array([0.0, 1.0, 0.7, 0.0])
        values[name] = (line.value_grad_hess(E), solve_newton(line, E, 1e-3, 200),
                        rh_line.plan(c, G, A, basis, nu, D, 1.0, 0.2, np.trace(P), warm, 12, 1e-3, 200),
                        rh_line.plan(c, G, A, basis, nu, D, 1.0, 0.2, np.trace(P), None, 12, 1e-3, 200))
    (f_c, sol_c, warm_c, cold_c), (f_n, sol_n, warm_n, cold_n) = values["c"], values["numpy"]
    for a, b_ in zip(f_c, f_n):
        assert rel(b_, a) <= 1e-12
    assert rel(sol_n[0], sol_c[0]) <= 1e-9 and sol_n[1] == pytest.approx(sol_c[1], rel=1e-12)
    assert sol_n[2:] == sol_c[2:]  # iterations, converged
    for (s_c, J_c, it_c, ok_c), (s_n, J_n, it_n, ok_n) in ((warm_c, warm_n), (cold_c, cold_n)):
        assert rel(s_n, s_c) <= 1e-9 and J_n == pytest.approx(J_c, rel=1e-12) and (it_n, ok_n) == (it_c, ok_c)


@needs_compiled
@pytest.mark.parametrize("seed", [40, 41])
def test_both_kernels_take_the_same_step(seed):
    """rh_line.LineStep: the same outcome for each fit mode, the same basis to 1e-14 and plan to 1e-9 relative."""
    P, (c, G), theta, nu, D, previous = step_case(seed)
    cases = ((c, G, rh_line.FIT_GIVEN, previous), (c, G - np.outer(nu, nu), rh_line.FIT_PREVIOUS, previous),
             (c, 0.5 * G, rh_line.FIT_PREVIOUS, previous), (c, G, rh_line.FIT_GIVEN, None))
    for case in cases:
        out = {}
        for name, module in KERNELS.items():
            rh_line.kernel = module
            out[name] = call_step(theta, P, nu, D, *case)
        (status_c, J_c, it_c, basis_c, G_c, n_c), (status_n, J_n, it_n, basis_n, G_n, n_n) = out["c"], out["numpy"]
        assert (status_c, it_c) == (status_n, it_n)
        np.testing.assert_allclose(basis_n, basis_c, atol=1e-14)
        np.testing.assert_allclose(G_n, G_c, rtol=1e-14)
        if status_c == rh_line.PLANNED:
            assert rel(n_n, n_c) <= 1e-9 and J_n == pytest.approx(J_c, rel=1e-12)


@needs_compiled
def test_planner_plans_the_same_on_both_kernels():
    """A paper-case3 run: every excitation the planner chose, within 1e-9 relative of the other kernel's."""
    runs = {}
    for name, module in KERNELS.items():
        rh_line.kernel = module
        runs[name] = run(get_scenario("paper-case3").replace(duration=40.0)).series
    n_c, n_np = runs["c"].n, runs["numpy"].n
    assert np.abs(n_c).max() > 1e-3  # it did excite
    assert np.abs(n_np - n_c).max() <= 1e-9 * np.abs(n_c).max()


def test_environment_variable_chooses_the_kernel():
    code = "from testbed.planning import rh_line; print(rh_line.kernel.__name__)"
    def child(value):
        env = dict(os.environ, **{rh_line.KERNEL_ENV: value})
        return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)

    assert child("numpy").stdout.strip() == "testbed.planning._rh_line_numpy"
    if compiled is not None:
        assert child("c").stdout.strip() == "testbed.planning._rh_line"
    bad = child("fortran")
    assert bad.returncode != 0 and "TESTBED_RH_KERNEL must be 'c' or 'numpy'" in bad.stderr


def test_missing_kernel_falls_back_to_numpy_with_one_warning(monkeypatch):
    monkeypatch.delenv(rh_line.KERNEL_ENV, raising=False)
    import testbed.planning

    monkeypatch.setitem(sys.modules, "testbed.planning._rh_line", None)  # the import fails as if never built
    monkeypatch.delattr(testbed.planning, "_rh_line", raising=False)
    fallback = rh_line._load_kernel()
    with pytest.warns(RuntimeWarning, match="not compiled: RH-NME plans in NumPy, about .* slower") as caught:
        assert fallback.plan is _rh_line_numpy.plan
    assert len(caught) == 1 and len(str(caught[0].message).splitlines()) == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert fallback.solve is _rh_line_numpy.solve  # warned once only
    monkeypatch.setenv(rh_line.KERNEL_ENV, "c")
    with pytest.raises(ImportError, match="TESTBED_RH_KERNEL=c but the RH-NME kernel"):
        rh_line._load_kernel()
