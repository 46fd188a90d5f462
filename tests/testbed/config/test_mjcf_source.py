"""What MuJoCo is handed and what it says: an MJCF's time step checked before use, includes
followed only as regular files within a size limit, the scenario file's wheel rules (nearly
parallel axes included) applied to a model read from MJCF, MuJoCo's messages in the user's words."""

import math
import os
import re

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from testbed.config.files import ScenarioFileError, scenario_from_toml
from testbed.config.mjcf import MjcfError, model_xml, read_mjcf
from testbed.config.mjcf.source import MAX_MJCF_BYTES, mujoco_message
from testbed.config.spacecraft import PRESETS
from testbed.config.validation import RANGES
from testbed.geometry import MIN_AXIS_SEPARATION_DEG

XML = model_xml(PRESETS["realizable"])


def model(folder, text, name="m.xml"):
    path = folder / name
    path.write_text(text)
    return path


@settings(max_examples=25, deadline=None)
@given(dt=st.one_of(st.sampled_from([0.0, -0.01, math.nan, math.inf, 1e-5, 2.0, 1e-4, 1.0, 0.01, 0.005]),
                    st.floats(1e-6, 5.0)))
def test_the_time_step_is_checked_before_use(tmp_path_factory, dt):
    path = model(tmp_path_factory.mktemp("dt"), re.sub(r'timestep="[^"]*"', f'timestep="{dt!r}"', XML))
    low, high, _ = RANGES["physics_dt"]
    if math.isfinite(dt) and low <= dt <= high:
        assert read_mjcf(path).mjcf == str(path.resolve())
    else:
        with pytest.raises(MjcfError, match="timestep") as e:
            read_mjcf(path)
        assert "\n" not in str(e.value) and "nan s" not in str(e.value)


INCLUDES = {
    "fifo": os.mkfifo, "directory": os.mkdir, "device": lambda p: os.symlink("/dev/zero", p),
    "loop": lambda p: os.symlink(p, p), "missing": lambda p: None,
    "too large": lambda p: p.write_bytes(b"<mujoco>" + b" " * MAX_MJCF_BYTES + b"</mujoco>"),
}


@settings(max_examples=12, deadline=None)
@given(kind=st.sampled_from(sorted(INCLUDES)))
def test_an_include_is_followed_only_as_a_regular_file_within_the_limit(tmp_path_factory, kind):
    folder = tmp_path_factory.mktemp("inc")
    INCLUDES[kind](folder / "part.xml")
    path = model(folder, XML.replace("<worldbody>", '<include file="part.xml"/>\n  <worldbody>', 1))
    with pytest.raises(MjcfError, match="part.xml") as e:
        read_mjcf(path)  # refused, never a hang
    assert "\n" not in str(e.value)


def test_a_regular_include_is_followed(tmp_path):
    (tmp_path / "part.xml").write_text("<mujoco><size memory='1M'/></mujoco>")
    path = model(tmp_path, XML.replace("<worldbody>", '<include file="part.xml"/>\n  <worldbody>', 1))
    assert read_mjcf(path).n_wheels == 4


def _quat_about_z_of(angle_deg: float) -> str:
    """The quaternion (wxyz) turning +z (a wheel's hinge) by ``angle_deg`` about x."""
    h = math.radians(angle_deg) / 2
    return f"{math.cos(h)!r} {math.sin(h)!r} 0 0"


@settings(max_examples=15, deadline=None)
@given(angle=st.floats(0.0, 3.0))
def test_nearly_parallel_axes_get_the_scenario_files_verdict(tmp_path_factory, angle):
    """Wheels 1 and 2 given axes ``angle`` deg apart, in an MJCF and in a scenario file."""
    folder = tmp_path_factory.mktemp("par")
    quats = re.findall(r'(<body name="wheel[12]"[^>]*?quat=")([^"]*)(")', XML)
    text = XML
    for (head, quat, tail), q in zip(quats, [_quat_about_z_of(0.0), _quat_about_z_of(angle)]):
        text = text.replace(head + quat + tail, head + q + tail, 1)
    mjcf = model(folder, text)
    axes = np.array(PRESETS["realizable"].spin_axes_B, dtype=float)
    axes[0], axes[1] = [0, 0, 1], [0, -math.sin(math.radians(angle)), math.cos(math.radians(angle))]
    toml = folder / "s.toml"
    toml.write_text(f'base = "paper-fig18"\n[spacecraft]\npreset = "realizable"\n[wheels]\naxes = {axes.tolist()}\n')
    verdicts = []
    for read, error in ((lambda: read_mjcf(mjcf), MjcfError), (lambda: scenario_from_toml(toml), ScenarioFileError)):
        try:
            read()
            verdicts.append("accepted")
        except error as e:
            verdicts.append("parallel" if "from parallel" in str(e) else str(e))
    assert verdicts[0] == verdicts[1] == ("parallel" if angle < MIN_AXIS_SEPARATION_DEG - 1e-6 else "accepted") \
        or abs(angle - MIN_AXIS_SEPARATION_DEG) < 1e-6, verdicts


@pytest.mark.parametrize("edit, words, not_words", [
    (lambda x: re.sub(r'mass="[^"]+"', 'mass="1e-20"', x, count=1), "no mass or inertia", "mjMINVAL"),
    (lambda x: x.replace('<body name="wheel1"', '<body name="bus"', 1), "two body elements are named 'bus'",
     "Element"),
    (lambda x: x.replace('integrator="RK4"', 'integrator="leapfrog"'), "not one of the values", "XML Error"),
])
def test_mujocos_messages_come_in_the_users_words(tmp_path, edit, words, not_words):
    with pytest.raises(MjcfError) as e:
        read_mjcf(model(tmp_path, edit(XML)))
    assert words in str(e.value) and not_words not in str(e.value) and "\n" not in str(e.value)


def test_mujoco_message_names_the_element_and_the_line():
    text = "Error: mass and inertia of moving bodies must be larger than mjMINVAL\nElement name 'bus', id 1, line 21\n"
    assert mujoco_message(text).endswith("(element 'bus', line 21)")
