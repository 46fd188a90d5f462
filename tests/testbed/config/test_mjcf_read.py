"""A spacecraft read from an MJCF file: the presets' files against their configurations, a
user's model against a hand sum over its bodies, and every refusal as one line and exit 2."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from testbed.cli import main
from testbed.config import PRESETS, get_scenario
from testbed.config.files import ScenarioFileError, scenario_from_toml
from testbed.config.mjcf import MjcfError, build_model, locked_inertia, read_mjcf
from testbed.run import run
from tests.helpers import MODELS_DIR

REL = 1e-12
PYRAMID = "examples/models/pyramid_spacecraft.xml"


@pytest.mark.parametrize("name", list(PRESETS))
def test_preset_files_read_back_as_their_configurations(name):
    cfg, read = PRESETS[name], read_mjcf(MODELS_DIR / f"{name}_spacecraft.xml")
    J = cfg.J_B_array
    assert np.abs(read.J_B_array - J).max() <= REL * np.abs(J).max()
    assert np.abs(read.G_B - cfg.G_B).max() <= REL
    assert read.I_w == cfg.I_w and read.I_transverse == cfg.I_transverse  # exactly, as written
    assert read.wheel_mass == cfg.wheel_mass and read.bus_mass == cfg.bus_mass
    assert np.abs(read.positions_B - cfg.positions_B).max() <= REL
    assert read.is_physical == cfg.is_physical and read.mjcf.endswith(f"{name}_spacecraft.xml")


@pytest.mark.parametrize("scenario, preset", [("paper-case3", "paper"), ("paper-fig18", "realizable")])
def test_a_preset_run_from_its_file_gives_the_config_summary_to_round_off(scenario, preset):
    base = get_scenario(scenario).replace(duration=150.0, spacecraft=PRESETS[preset])
    from_config = run(base).summary.to_dict()
    from_file = run(base.replace(spacecraft=read_mjcf(MODELS_DIR / f"{preset}_spacecraft.xml"))).summary.to_dict()
    for key, value in from_config.items():
        if key in ("wall_s", "max_drive_accel_err"):  # time; a round-off level itself
            continue
        if isinstance(value, (float, list)):
            np.testing.assert_allclose(from_file[key], value, rtol=1e-8, atol=1e-12, err_msg=key)
        else:
            assert from_file[key] == value, key
    assert from_file["max_drive_accel_err"] < 1e-9


def _rotation(body: ET.Element) -> np.ndarray:
    """A body's orientation in its parent from its MJCF attributes (degrees; euler is intrinsic xyz)."""
    if "euler" in body.attrib:
        return Rotation.from_euler("XYZ", [float(x) for x in body.get("euler").split()], degrees=True).as_matrix()
    if "zaxis" in body.attrib:  # the shortest rotation taking z to the axis
        z = np.array([float(x) for x in body.get("zaxis").split()])
        z /= np.linalg.norm(z)
        v = np.cross([0, 0, 1.0], z)
        return Rotation.from_rotvec(v / np.linalg.norm(v) * np.arccos(z[2])).as_matrix()
    return np.eye(3)


def _hand_bodies(body: ET.Element, R: np.ndarray, p: np.ndarray, out: list) -> list:
    """(mass, centre of mass, inertia about it, spin axis or None) of every body, bus frame."""
    inertial = body.find("inertial")
    com = p + R @ np.array([float(x) for x in inertial.get("pos").split()])
    inertia = R @ np.diag([float(x) for x in inertial.get("diaginertia").split()]) @ R.T
    axis = R[:, 2] if body.find("joint") is not None else None  # the wheels' hinges are along z
    out.append((float(inertial.get("mass")), com, inertia, axis, inertial.get("diaginertia")))
    for child in body.findall("body"):
        Rc = R @ _rotation(child)
        _hand_bodies(child, Rc, p + R @ np.array([float(x) for x in child.get("pos").split()]), out)
    return out


def test_pyramid_example_against_a_hand_sum_over_its_bodies():
    """J about the centre of mass, axes and spin inertias from the file's numbers, without MuJoCo."""
    bus = ET.parse(PYRAMID).getroot().find("worldbody/body")
    bodies = _hand_bodies(bus, np.eye(3), np.zeros(3), [])
    m = np.array([b[0] for b in bodies])
    c = sum(b[0] * b[1] for b in bodies) / m.sum()
    J = sum(I + mass * ((r - c) @ (r - c) * np.eye(3) - np.outer(r - c, r - c)) for mass, r, I, _, _ in bodies)
    wheels = [b for b in bodies if b[3] is not None]
    read = read_mjcf(PYRAMID)
    assert len(bodies) == 10 and read.n_wheels == 6 == len(wheels)
    assert np.abs(read.J_B_array - J).max() <= REL * np.abs(J).max()
    assert np.abs(read.G_B - np.array([w[3] for w in wheels]).T).max() <= REL
    assert read.I_w == tuple(float(w[4].split()[2]) for w in wheels)  # per wheel, exactly as written
    assert np.abs(read.positions_B - np.array([w[1] - c for w in wheels])).max() <= REL
    assert read.bus_mass == pytest.approx(m.sum() - 6.0) and read.max_wheel_torque == pytest.approx(0.1)
    # Appendages make J a full matrix; the mass matrix agrees (a second computation in MuJoCo).
    assert abs(J[1, 2]) > 1e-3
    assert np.abs(locked_inertia(build_model(read)) - J).max() <= REL * np.abs(J).max()


AXES = ["1 0 0", "0 1 0", "0 0 1", "1 1 1"]


def model_xml(axes=AXES, option='gravity="0 0 0"', flags='<flag contact="disable"/>', free="<freejoint/>",
              bus_pos="0 0 0", rotor="0.0006 0.0006 0.001", rotor_pos="0 0 0", hinge="", motors=None, world="",
              motor="motor") -> str:
    """A four-wheel spacecraft the reader accepts; each argument changes one thing."""
    wheels = "".join(
        f'<body name="w{i}" pos="0.2 0 {0.1 * i}" zaxis="{a}">'
        f'<inertial pos="{rotor_pos}" mass="1" diaginertia="{rotor}"/><joint name="w{i}" type="hinge" {hinge}/></body>'
        for i, a in enumerate(axes))
    motors = len(axes) if motors is None else motors
    actuators = "".join(f'<{motor} name="m{i}" joint="w{i}"/>' for i in range(motors))
    return (f'<mujoco><option timestep="0.01" integrator="RK4" {option}>{flags}</option><worldbody>{world}'
            f'<body name="bus" pos="{bus_pos}">{free}<inertial pos="0 0 0" mass="50" diaginertia="4 5 6"/>'
            f'{wheels}</body></worldbody><actuator>{actuators}</actuator></mujoco>')


PROBE = '<body name="probe" pos="3 0 0"><freejoint/><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/></body>'
REFUSED = {
    "compile error": ({"hinge": 'type="bogus"'}, "MuJoCo cannot compile it"),
    "no free joint": ({"free": ""}, "no free joint"),
    "two free joints": ({"world": PROBE}, "2 free joints"),
    "three wheels": ({"axes": AXES[:3]}, "3 hinge wheels; null motion needs at least 4"),
    "not axisymmetric": ({"rotor": "0.0006 0.0007 0.001"}, "not axisymmetric about its hinge"),
    "unbalanced": ({"rotor_pos": "0.001 0 0"}, "off its hinge axis"),
    "gravity": ({"option": 'gravity="0 0 -9.81"'}, "gravity is on"),
    "contacts": ({"flags": "", "world": '<geom type="plane" size="5 5 0.1"/>'}, "contacts are on"),
    "limit": ({"hinge": 'range="-1 1" limited="true"'}, "has a limit"),
    "spring": ({"hinge": 'stiffness="0.1"'}, "has a spring"),
    "armature": ({"hinge": 'armature="0.01"'}, "has armature"),
    "no actuator": ({"motors": 3}, "hinge 'w3' has no actuator"),
    "not a motor": ({"motor": "velocity"}, "is not a torque motor"),
    "axes in a plane": ({"axes": ["1 0 0", "0 1 0", "1 1 0", "1 -1 0"]}, "do not span R^3"),
    "warns at the first step": ({"bus_pos": "2e10 0 0"}, "MuJoCo warns at the first step (mjWARN_BADQPOS)"),
}


@pytest.mark.parametrize("case", list(REFUSED))
def test_refusals_are_one_line_and_exit_2(tmp_path, capsys, case):
    changes, needle = REFUSED[case]
    path = tmp_path / "user.xml"
    path.write_text(model_xml(**changes))
    with pytest.raises(MjcfError, match=needle.replace("(", r"\(").replace(")", r"\)").replace("^", r"\^")):
        read_mjcf(path)
    assert main(["crosscheck", "--mjcf", str(path), "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("testbed: error: ") and needle in err and err.count("\n") == 1 and str(path) in err


def test_the_accepted_template_and_a_gear_on_the_motors(tmp_path):
    path = tmp_path / "user.xml"
    path.write_text(model_xml().replace('joint="w0"', 'joint="w0" gear="0.01" ctrlrange="-5 5"')
                    .replace('<motor name="m1"', '<motor gear="-2" ctrlrange="-0.025 0.025" name="m1"')
                    .replace('<motor name="m2"', '<motor ctrlrange="-0.05 0.05" name="m2"')
                    .replace('<motor name="m3"', '<motor ctrlrange="-0.05 0.05" name="m3"'))
    cfg = read_mjcf(path)
    assert cfg.n_wheels == 4 and cfg.max_wheel_torque == pytest.approx(0.05) and cfg.I_w == 0.001
    path.write_text(model_xml().replace('<motor name="m1"', '<motor ctrlrange="-1 1" name="m1"'))
    with pytest.raises(MjcfError, match="some wheel motors have a ctrlrange"):
        read_mjcf(path)


def test_scenario_file_names_an_mjcf_relative_to_itself(tmp_path):
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "sc.xml").write_text(model_xml())
    theta0 = "[[1, 0.05, 0], [0, 1, 0.05], [0.05, 0, 1], [0.6, 0.6, 0.5]]"
    p = tmp_path / "s.toml"
    p.write_text(f'base = "paper-fig18"\n[spacecraft]\nmjcf = "models/sc.xml"\n[wheels]\nmax_speed = 500.0\n'
                 f'[estimator]\ntheta0 = {theta0}\n')
    s = scenario_from_toml(p)
    assert s.spacecraft.mjcf == str((tmp_path / "models" / "sc.xml").resolve()) and s.spacecraft.max_wheel_speed == 500
    for extra, needle in (("bus_mass = 3.0", r"\[spacecraft\] bus_mass: the spacecraft is read from mjcf"),
                          ("[wheels]\nmax_torque = 1.0", r"\[wheels\] max_torque: the wheels are read from"),
                          ("preset = \"paper\"", r"\[spacecraft\] preset")):
        p.write_text(f'base = "paper-fig18"\n[spacecraft]\nmjcf = "models/sc.xml"\n{extra}\n')
        with pytest.raises(ScenarioFileError, match=needle):
            scenario_from_toml(p)
    p.write_text('base = "paper-fig18"\n[spacecraft]\nmjcf = "models/nope.xml"\n')
    with pytest.raises(ScenarioFileError, match=r"\[spacecraft\] mjcf: MJCF file .*nope.xml' does not exist"):
        scenario_from_toml(p)


def test_model_option_needs_an_estimate_for_as_many_wheels(capsys):
    assert main(["run", "paper-case3", "--mjcf", PYRAMID, "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert "--mjcf" in err and "[estimator] theta0 has 4 rows for 6 wheels" in err and err.count("\n") == 1
