import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from testbed.cli import single_threaded_blas  # noqa: E402

single_threaded_blas()  # as the command line runs


@pytest.fixture
def stop_plant_at(monkeypatch):
    """``stop_plant_at(t, exc)``: MujocoPlant.step raises ``exc`` from simulated time ``t`` [s] on."""
    from testbed.physics.mujoco_plant import MujocoPlant

    real_step = MujocoPlant.step

    def stop(t_stop: float, exc: BaseException) -> None:
        def failing_step(self, u, duration):
            if self.data.time >= t_stop - 1e-9:
                raise exc
            return real_step(self, u, duration)

        monkeypatch.setattr(MujocoPlant, "step", failing_step)

    return stop
