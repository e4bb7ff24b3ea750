"""Robot models by plant name or path: one model per file version, shared read-only."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest

from controllers.dynamics.robot_files import find_robot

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
