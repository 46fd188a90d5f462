"""The Dask client a campaign runs on: a remote scheduler, or a local cluster on 127.0.0.1."""

from __future__ import annotations

import contextlib
import os
import socket
import warnings
from typing import Iterator

from testbed.config.validation import require_integer

DASHBOARD_PORT = 8787  # Dask's own default


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None,
                dashboard: bool = True) -> Iterator:
    """A ``distributed.Client``: on the scheduler at ``scheduler`` (e.g. ``tcp://host:8786``),
    or on a local cluster of ``workers`` (default: one per core) single-threaded processes.

    The local cluster listens on 127.0.0.1 only, its dashboard (``dashboard=True``) on
    127.0.0.1:8787 or, when that is taken, another free port (the link says which).
    """
    from dask.system import CPU_COUNT
    from distributed import Client, LocalCluster

    if scheduler is not None:
        if workers is not None:
            raise ValueError("workers sizes a local cluster; with a scheduler, start as many workers as "
                             "wanted where the cluster runs")
        with Client(scheduler) as client:
            yield client
        return
    if workers is not None:
        require_integer(workers, "workers", 1)
    # Small linear algebra: BLAS threads only cost (see testbed.cli.single_threaded_blas); a user's value wins.
    env = {"OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "1")}
    # Without the dashboard the scheduler still serves health checks over HTTP: on a free port.
    with warnings.catch_warnings():
        # Taken between the probe and Dask's bind: Dask moves to another port, as asked, in three lines.
        warnings.filterwarnings("ignore", message="Port .* is already in use")
        cluster = LocalCluster(n_workers=workers or CPU_COUNT, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=_dashboard_address() if dashboard else "127.0.0.1:0",
                               scheduler_kwargs={"dashboard": dashboard}, env=env)
    with cluster, Client(cluster) as client:
        yield client


def _dashboard_address(port: int = DASHBOARD_PORT) -> str:
    """``127.0.0.1:<port>`` if it is free, else ``127.0.0.1:0`` (any free port)."""
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return "127.0.0.1:0"
    return f"127.0.0.1:{port}"
