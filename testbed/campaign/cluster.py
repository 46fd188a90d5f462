"""The Dask client a campaign runs on: a remote scheduler, or a local cluster on 127.0.0.1."""

from __future__ import annotations

import contextlib
import os
from typing import Iterator

from testbed.config.validation import require_integer


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None,
                dashboard: bool = True) -> Iterator:
    """A ``distributed.Client``: on the scheduler at ``scheduler`` (e.g. ``tcp://host:8786``),
    or on a local cluster of ``workers`` (default: one per core) single-threaded processes.

    The local cluster listens on 127.0.0.1 only, its dashboard (``dashboard=True``) on
    127.0.0.1:8787 or, when that is taken, another free port (with a warning).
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
    with LocalCluster(n_workers=workers or CPU_COUNT, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:8787" if dashboard else "127.0.0.1:0",
                      scheduler_kwargs={"dashboard": dashboard}, env=env) as cluster, Client(cluster) as client:
        yield client
