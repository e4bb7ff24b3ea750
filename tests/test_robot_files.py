"""Robot models by plant name or path: one model per file version, shared read-only."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest

from controllers.dynamics.robot_files import find_robot
from cosim.errors import InputError

from .conftest import ROOT

WAM_FILE = ROOT / "fmus" / "wam4" / "robot.toml"


def test_a_plant_name_and_its_robot_file_share_one_read_only_model():
    by_name, by_path = find_robot("wam4"), find_robot(str(WAM_FILE))
    assert by_name is by_path
    for array in (by_name.j2mp, by_name.gravity, by_name.rotor_inertia, by_name.links[0].com):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 0.0
    with pytest.raises(TypeError):  # the robot file's tables too
        by_name.data["motor"]["ripple"] = 0.0
    with pytest.raises(TypeError):
        by_name.data["postures"]["home"][0] = 1.0


def test_an_edited_robot_file_is_read_again_in_the_same_process(tmp_path):
    path = tmp_path / "robot.toml"
    shutil.copyfile(WAM_FILE, path)
    before = find_robot(str(path))
    text = path.read_text().replace("gravity = [0.0, 0.0, -9.81]", "gravity = [0.0, 0.0, -9.80665]")
    assert text != path.read_text()
    path.write_text(text)
    os.utime(path, ns=(path.stat().st_atime_ns, path.stat().st_mtime_ns + 10**9))  # a later version of it
    after = find_robot(str(path))
    assert after is not before
    assert np.array_equal(after.gravity, [0.0, 0.0, -9.80665]) and before.gravity[2] == -9.81


@pytest.mark.parametrize(
    "edit, message",
    [
        (("[[joint]]\n", "[[joint]]\nprismatic = 1\n"), r"joint\[0\]\.prismatic must be true or false, got 1"),
        (("[tool]", "[tool]\nrotation = [1, 0, 0, 0, 1, 0, 0, 0, 2]"), r"tool\.rotation is not a rotation"),
        (("[tool]", "[tool]\norigin = [0.0, 0.1]"), r"tool\.rotation must have 9 numbers .* tool\.origin 3"),
    ],
)
def test_a_bad_joint_kind_or_tool_offset_is_named(tmp_path, edit, message):
    path = tmp_path / "robot.toml"
    path.write_text((ROOT / "fmus" / "wam4" / "robot.toml").read_text().replace(*edit, 1))
    with pytest.raises(InputError, match=message) as error:
        find_robot(path)
    assert str(path) in str(error.value)


def test_a_prismatic_joint_slides_along_z_and_the_tool_offset_follows_the_dh_part(tmp_path):
    """A prismatic joint adds q to d; the tool frame is the DH tool part, then the stored rotation and origin."""
    from controllers.dynamics.robot import dh_transform, load_robot

    text = (
        (ROOT / "fmus" / "wam4" / "robot.toml").read_text().replace("[[joint]]\n", "[[joint]]\nprismatic = true\n", 1)
    )
    rotation = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    text = text.replace(
        "[tool]", f"[tool]\nrotation = {[float(x) for x in rotation.ravel()]}\norigin = [0.01, 0.02, 0.03]", 1
    )
    (tmp_path / "robot.toml").write_text(text)
    robot = load_robot(tmp_path / "robot.toml")
    first = robot.links[0]
    assert robot.prismatic.tolist() == [True, False, False, False]
    q = np.array([0.2, 0.3, -0.4, 0.5])
    R1, p1 = robot.frames(q)[0]
    assert np.allclose(R1, dh_transform(first.alpha, first.a, first.d, first.theta_offset)[0], atol=1e-15)
    assert np.allclose(p1, dh_transform(first.alpha, first.a, first.d + 0.2, first.theta_offset)[1], atol=1e-15)
    R4, p4 = robot.frames(q)[3]
    R_dh, p_dh = dh_transform(*robot.tool)
    R_tool, p_tool = robot.frames(q)[-1]
    assert np.allclose(R_tool, R4 @ R_dh @ rotation, atol=1e-15)
    assert np.allclose(p_tool, p4 + R4 @ (p_dh + R_dh @ [0.01, 0.02, 0.03]), atol=1e-15)
