"""``estimators`` is a library of its own: it imports and identifies in a virtual environment that
holds numpy, scipy and filterpy only (the package's source on the path, nothing of the testbed)."""

import json
import subprocess
import venv
from pathlib import Path

import filterpy
import numpy
import scipy

ROOT = Path(__file__).resolve().parents[2]

#: Run inside the bare environment: what must fail to import, then a batch identification.
SCRIPT = r"""
import importlib, json, sys
refused = {}
for name in ("mujoco", "rerun", "dask", "pyarrow", "matplotlib", "testbed"):
    try:
        importlib.import_module(name)
        refused[name] = False
    except ImportError:
        refused[name] = True
import numpy as np
import estimators
rng = np.random.default_rng(7)
n, k, I_w, sigma = 4, 400, 1e-3, 1e-4
A = rng.normal(size=(n, 3))
theta_true = (A / np.linalg.norm(A, axis=1, keepdims=True)).ravel()  # unit axes a_i, stacked
nu = rng.normal(scale=300.0, size=(k, n))
y = np.array([estimators.regressor(v, I_w) @ theta_true for v in nu]) + rng.normal(scale=sigma, size=(k, 3))
rls = estimators.RecursiveLeastSquares(np.zeros(3 * n), np.eye(3 * n) / 3, sigma**2 * np.eye(3), I_w)
post = estimators.identify_log(rls, nu, y, 1.0)
third_party = sorted({m.split(".")[0] for m in sys.modules} & {"mujoco", "rerun", "dask", "pyarrow", "matplotlib",
                                                               "testbed", "pandas", "tqdm"})
print(json.dumps({"refused": refused, "error": float(np.abs(post.theta_hat - theta_true).max()),
                  "nees": post.nees(theta_true), "n_absorbed": post.n_absorbed, "loaded": third_party,
                  "file": estimators.__file__}))
"""


def test_import_and_batch_identification_with_numpy_scipy_filterpy_only(tmp_path):
    env_dir = tmp_path / "bare"
    venv.EnvBuilder(with_pip=False, system_site_packages=False).create(env_dir)
    python = env_dir / "bin" / "python"
    site = Path(subprocess.run([python, "-I", "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                               capture_output=True, text=True, check=True).stdout.strip())
    # The three packages (and their bundled shared libraries) linked in from this environment.
    for module in (numpy, scipy, filterpy):
        package = Path(module.__file__).parent
        for path in [package, package.with_name(package.name + ".libs")]:
            if path.exists():
                (site / path.name).symlink_to(path, target_is_directory=True)
    source = tmp_path / "source"
    source.mkdir()
    (source / "estimators").symlink_to(ROOT / "estimators", target_is_directory=True)
    (site / "estimators_source.pth").write_text(f"{source}\n")
    out = subprocess.run([python, "-I", "-c", SCRIPT], capture_output=True, text=True, timeout=120,
                         env={"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1"}, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["refused"] == dict.fromkeys(("mujoco", "rerun", "dask", "pyarrow", "matplotlib", "testbed"), True)
    assert report["loaded"] == []
    assert Path(report["file"]).resolve() == (ROOT / "estimators" / "__init__.py").resolve()
    assert report["n_absorbed"] == 400
    # 400 samples at |I_w nu| ~ 0.6 N m s and 1e-4 N m s noise: the axes to ~1e-6 (a 12-dof NEES
    # beyond 40 has probability below 1e-4).
    assert report["error"] < 1e-4
    assert 0.0 < report["nees"] < 40.0
