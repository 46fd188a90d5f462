import dataclasses

import numpy as np
import pytest

from testbed.config.spacecraft import PAPER, PRESETS, REALIZABLE, SpacecraftConfig


def test_paper_preset_is_flagged_nonphysical_and_keeps_exact_J():
    assert not PAPER.is_physical
    assert PAPER.allow_nonphysical_inertia
    assert "triangle" in PAPER.note
    assert np.array_equal(PAPER.J_B_array, np.diag([10.0, 20.0, 60.0]))


def test_realizable_preset_is_physical():
    assert REALIZABLE.is_physical and not REALIZABLE.allow_nonphysical_inertia
    assert set(PRESETS) == {"paper", "realizable"}


def test_nonphysical_inertia_refused_without_flag():
    with pytest.raises(ValueError, match="triangle inequality.*allow_nonphysical_inertia"):
        dataclasses.replace(PAPER, allow_nonphysical_inertia=False)


@pytest.mark.parametrize("change, match", [
    ({"J_B": np.diag([-1.0, 20, 60]).tolist()}, "not all positive"),
    ({"J_B": [[1.0, 2.0], [3.0, 4.0]]}, "shape"),
    ({"J_B": np.diag([np.nan, 20, 60]).tolist()}, "NaN"),
    ({"spin_axes_B": ((1, 0, 0), (0, 1, 0), (0, 0, 1))}, "at least 4"),
    ({"spin_axes_B": ((1, 0, 0), (0, 1, 0), (1, 1, 0), (0, 0, 0))}, r"\[wheels\] axes row 4 has norm 0"),
    ({"I_w": 0.0}, "I_w"),
    ({"I_transverse": 0.0004}, "I_transverse"),
    ({"wheel_mass": -1.0}, "wheel_mass"),
    ({"wheel_positions_B": ((0, 0, 0),)}, r"\[wheels\] positions has 1 rows for 4 wheels"),
    ({"J_B": np.diag([0.001, 0.001, 0.0015]).tolist()}, "bus"),  # wheels alone outweigh it
    ({"I_w": (0.001, 0.001)}, "I_w has 2 values for 4 wheels"),
    ({"I_w": (0.001, 0.001, -0.001, 0.001)}, r"\[spacecraft\] I_w must be numbers in \[1e-8, 10\] kg m\^2; wheel 3 has -0.001"),
    ({"I_w": (0.001, 0.001, 0.0013, 0.001)}, r"wheel 3: \[spacecraft\] I_transverse = 0.0006 < \[spacecraft\] I_w / 2"),
    ({"wheel_mass": "heavy"}, "wheel_mass must be a number or a list of 4 numbers"),
    ({"mjcf": 3}, "mjcf must be a path"),
])
def test_bad_configs_refused(change, match):
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(REALIZABLE, **change)


def test_locked_inertia_decomposition_adds_back_to_J():
    cfg = REALIZABLE
    total = cfg.bus_inertia_B() + cfg.bus_mass * (cfg.bus_com_B() @ cfg.bus_com_B() * np.eye(3)
                                                  - np.outer(cfg.bus_com_B(), cfg.bus_com_B()))
    for i, r in enumerate(cfg.positions_B):
        total += cfg.wheel_inertia_B(i) + cfg.wheel_mass * (r @ r * np.eye(3) - np.outer(r, r))
    assert np.allclose(total, cfg.J_B_array, rtol=0, atol=1e-13)
    com = cfg.bus_mass * cfg.bus_com_B() + cfg.wheel_mass * cfg.positions_B.sum(axis=0)
    assert np.allclose(com, 0, atol=1e-15)


def test_config_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        PAPER.I_w = 1.0  # type: ignore[misc]
    assert isinstance(SpacecraftConfig.__dataclass_params__.frozen, bool)
