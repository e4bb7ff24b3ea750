"""The plant build path: generated model descriptions, validation, caching."""

from __future__ import annotations

import shutil
import tomllib
import zipfile

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from cosim.errors import BuildError
from cosim.fmubuild import build_fmu, find_plant, load_plant_spec

from .conftest import ROOT


@pytest.mark.parametrize("version", [2, 3])
def test_built_fmu_is_valid_with_sources_and_binary(msd_fmu, version):
    path = msd_fmu[version]
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    assert md.fmiVersion == f"{version}.0"
    names = {v.name: v for v in md.modelVariables}
    assert names["x"].causality == "output" and names["x"].unit == "m"
    assert names["m"].causality == "parameter" and float(names["m"].start) == 1.0
    with zipfile.ZipFile(path) as zf:
        files = zf.namelist()
    assert "sources/msd.c" in files and "sources/cm_config.h" in files
    assert any(f.startswith("binaries/") and f.endswith("msd.so") for f in files)


def test_cache_hit_returns_same_file_without_rebuilding(msd_fmu):
    before = msd_fmu[3].stat().st_mtime_ns
    again = build_fmu(ROOT / "fmus" / "msd", 3)
    assert again == msd_fmu[3]
    assert again.stat().st_mtime_ns == before


def test_changed_source_changes_the_build(tmp_path, msd_fmu):
    plant = tmp_path / "msd"
    shutil.copytree(ROOT / "fmus" / "msd", plant)
    source = plant / "sources" / "msd.c"
    source.write_text(source.read_text() + "\n/* changed */\n")
    rebuilt = build_fmu(plant, 3, out_dir=tmp_path / "out")
    assert rebuilt.name == "msd.fmu"
    assert rebuilt.read_bytes() != msd_fmu[3].read_bytes()


def test_builds_are_byte_reproducible_and_copies_keep_the_versions_apart(tmp_path, monkeypatch):
    """Two builds of the same sources in two empty caches, minutes apart or not, give the same
    bytes (fixed zip timestamps and order); --out holds the FMI 2.0 and 3.0 builds side by side."""
    import hashlib

    digests = {}
    for cache in ("first", "second"):
        monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path / cache))
        for version in (2, 3):
            built = build_fmu(ROOT / "fmus" / "msd", version, out_dir=tmp_path / cache / "out")
            digests.setdefault(version, set()).add(hashlib.sha256(built.read_bytes()).hexdigest())
    assert all(len(d) == 1 for d in digests.values()) and digests[2] != digests[3]
    assert sorted(p.name for p in (tmp_path / "second" / "out").iterdir()) == ["msd.fmu", "msd_fmi2.fmu"]


def test_compiler_error_is_reported_with_its_output(tmp_path):
    plant = tmp_path / "broken"
    shutil.copytree(ROOT / "fmus" / "msd", plant)
    (plant / "sources" / "msd.c").write_text("this is not C;\n")
    with pytest.raises(BuildError, match="building msd failed"):
        build_fmu(plant, 2)


def test_plant_spec_errors_name_the_key(tmp_path):
    plant = tmp_path / "p"
    shutil.copytree(ROOT / "fmus" / "msd", plant)
    text = (plant / "fmu.toml").read_text().replace('causality = "input"', 'causality = "inptu"')
    (plant / "fmu.toml").write_text(text)
    with pytest.raises(BuildError, match=r"variable\[0\]\.causality: 'inptu'; did you mean 'input'"):
        load_plant_spec(plant)


def test_unknown_plant_name_suggests_known_ones():
    with pytest.raises(BuildError, match="no plant named 'mds'; did you mean 'msd'"):
        find_plant("mds")


def test_the_arm_plant_is_a_base_every_robot_folder_extends():
    """fmus/arm holds the serial-arm sources and variables; each robot folder only its robot file."""
    for name in ("wam4", "panda", "ur5", "planar2"):
        spec = load_plant_spec(ROOT / "fmus" / name)
        assert spec.sources_dir == (ROOT / "fmus" / "arm" / "sources").resolve()
        assert spec.identifier == name and spec.data_file == (ROOT / "fmus" / name / "robot.toml").resolve()
        assert sorted(p.name for p in (ROOT / "fmus" / name).iterdir()) == ["fmu.toml", "robot.toml"]
    with pytest.raises(BuildError, match=r"fmus/arm/fmu.toml: model.data: .*a base for robot folders"):
        load_plant_spec(ROOT / "fmus" / "arm")


def test_a_plant_folder_outside_fmus_extends_the_arm_by_name(tmp_path):
    """The URDF converter writes a plant folder anywhere; it extends the arm by plant name and builds."""
    from controllers.tools.urdf import main

    main(["panda", "--out", str(tmp_path / "my_panda"), "--name", "my_panda"])
    spec = load_plant_spec(tmp_path / "my_panda")
    assert spec.identifier == "my_panda" and spec.sources_dir == (ROOT / "fmus" / "arm" / "sources").resolve()
    assert len(spec.variables) == len(load_plant_spec(ROOT / "fmus" / "panda").variables)


@pytest.mark.slow
def test_cosim_fmu_build_builds_a_plant_folder_written_outside_fmus(tmp_path):
    """The README's two commands for another arm, with the folder outside the repository: it builds,
    validates, and is the panda with another name."""
    import subprocess
    import sys

    folder = tmp_path / "elsewhere" / "my_panda"
    convert = [sys.executable, "-m", "controllers.tools.urdf", "panda", "--out", str(folder), "--name", "my_panda"]
    assert subprocess.run(convert, capture_output=True, text=True, cwd=tmp_path).returncode == 0
    done = subprocess.run(
        [sys.executable, "-m", "cosim", "fmu", "build", str(folder), "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    fmu = tmp_path / "my_panda.fmu"
    assert validate_fmu(str(fmu)) == []
    built = {v.name for v in read_model_description(str(fmu)).modelVariables}
    reference = {v.name for v in read_model_description(str(build_fmu(ROOT / "fmus" / "panda", 3))).modelVariables}
    assert built == reference


def test_a_plant_spec_is_read_again_exactly_when_one_of_its_files_changed(tmp_path):
    """Asked again with its files unchanged, the spec read before comes back (a run asks several times);
    a changed definition is read afresh, and a source gone is refused, not served from memory."""
    import shutil

    folder = tmp_path / "msd"
    shutil.copytree(ROOT / "fmus" / "msd", folder)
    first = load_plant_spec(folder)
    assert load_plant_spec(folder) is first
    definition = folder / "fmu.toml"
    definition.write_text(definition.read_text().replace("driven by a force", "driven by a force, edited"))
    edited = load_plant_spec(folder)
    assert edited is not first and edited.description == "Mass-spring-damper driven by a force, edited"
    assert load_plant_spec(folder) is edited
    (folder / "sources" / "msd.c").unlink()
    with pytest.raises(BuildError, match=r"model.sources: no file .*msd.c"):
        load_plant_spec(folder)


def test_extends_errors_name_the_file_and_key(tmp_path):
    folder = tmp_path / "p"
    folder.mkdir()
    (folder / "fmu.toml").write_text('[model]\nextends = "armm"\nidentifier = "p"\ndata = "robot.toml"\n')
    with pytest.raises(BuildError, match=r"p/fmu.toml: model.extends: no plant named 'armm'.*arm"):
        load_plant_spec(folder)
    (folder / "fmu.toml").write_text('[model]\nextends = "../nowhere"\nidentifier = "p"\n')
    with pytest.raises(BuildError, match=r"model.extends: .*nowhere is not a plant folder"):
        load_plant_spec(folder)
    (folder / "fmu.toml").write_text('[model]\nextends = "."\nidentifier = "p"\n')
    with pytest.raises(BuildError, match=r"model.extends: the folder extends itself"):
        load_plant_spec(folder)


def test_only_the_listed_constants_reach_the_c_code():
    """cm_data.h holds the arm's compile-time constants (geometry, inertias, transmission) and none of
    the numbers that are parameters: code cannot read a torque limit that --set would not change."""
    from cosim.fmubuild import data_header

    spec = load_plant_spec(ROOT / "fmus" / "wam4")
    header = data_header(spec.data, spec.data_file, spec.constants)
    assert "#define ROBOT_DOF 4" in header and "TRANSMISSION_J2MP[16]" in header and "JOINT_MASS[4]" in header
    for shadow in ("MOTOR_TORQUE_LIMIT", "TRANSMISSION_CABLE_STIFFNESS", "FRICTION_VISCOUS", "SIMULATION_INTERNAL"):
        assert shadow not in header
    parameters = {v.name for v in spec.variables if v.causality == "parameter"}
    assert {"torque_limit", "cable_stiffness", "internal_step"} <= parameters


def test_a_parameter_start_takes_its_data_default_where_the_robot_file_has_none():
    """internal_order comes from [simulation] where a robot file gives it (the WAM: 5) and from the
    arm's [model.data_defaults] where it does not (the other arms, and robot files written before it
    existed: RK4, as they were chosen with)."""
    orders = {}
    for name in ("wam4", "panda", "ur5", "planar2"):
        spec = load_plant_spec(ROOT / "fmus" / name)
        has_key = "internal_order" in tomllib.loads(spec.data_file.read_text())["simulation"]
        (order,) = [v.start for v in spec.variables if v.name == "internal_order"]
        orders[name] = (has_key, order)
    assert orders == {
        "wam4": (True, (5.0,)),
        "panda": (False, (4.0,)),
        "ur5": (False, (4.0,)),
        "planar2": (False, (4.0,)),
    }


def _robot_folder(tmp_path, model_lines: str) -> object:
    folder = tmp_path / "arm_copy"
    folder.mkdir()
    shutil.copyfile(ROOT / "fmus" / "wam4" / "robot.toml", folder / "robot.toml")
    (folder / "fmu.toml").write_text(
        f'[model]\nidentifier = "arm_copy"\nextends = "{ROOT / "fmus" / "arm"}"\ndata = "robot.toml"\n{model_lines}'
    )
    return folder


@pytest.mark.parametrize(
    "model_lines, message",
    [
        ('constants = ["robot.dof", "motor.torque_limit"]', r"'motor.torque_limit' is also a parameter's start value"),
        ('constants = ["robot.dof", "joint.masss"]', r"model.constants: 'joint.masss': the data file has no"),
        ('constants = ["robot.name"]', r"'robot.name' is not a number"),
        ("max_substep = 5e-5", r"model.max_substep: the sub-step is also the parameter internal_step"),
    ],
)
def test_a_shadow_constant_or_a_second_substep_is_refused(tmp_path, model_lines, message):
    with pytest.raises(BuildError, match=message):
        load_plant_spec(_robot_folder(tmp_path, model_lines))


def test_a_plant_without_any_substep_is_refused(tmp_path):
    plant = tmp_path / "p"
    shutil.copytree(ROOT / "fmus" / "msd", plant)
    text = (plant / "fmu.toml").read_text()
    (plant / "fmu.toml").write_text("\n".join(line for line in text.splitlines() if "max_substep" not in line))
    with pytest.raises(BuildError, match=r"model.max_substep: required \(s\), unless a parameter internal_step"):
        load_plant_spec(plant)


def _ball_folder(tmp_path, replace: tuple[str, str]):
    plant = tmp_path / "ball"
    shutil.copytree(ROOT / "tests" / "fmus" / "ball", plant)
    text = (plant / "fmu.toml").read_text()
    assert replace[0] in text
    (plant / "fmu.toml").write_text(text.replace(*replace, 1))
    return plant


@pytest.mark.parametrize(
    ("replace", "message"),
    [
        (('interfaces = ["model_exchange"]', 'interfaces = ["model_exchnage"]'), "did you mean 'model_exchange'"),
        (('interfaces = ["model_exchange"]', "interfaces = []"), "model.interfaces: a non-empty list"),
        (
            ('interfaces = ["model_exchange"]', 'interfaces = ["model_exchange", "co_simulation"]\nmax_substep = 1e-3'),
            "events need model exchange only",
        ),
        (("states = 2", "states = 3"), "the variables marked state = true hold 2 values"),
        (("event_indicators = 1", "event_indicators = -1"), "model.event_indicators: >= 0"),
        (('name = "h"\ncausality = "output"', 'name = "h"\ncausality = "input"'), "'h'.state: a state is a Float64"),
    ],
)
def test_model_exchange_settings_are_checked(tmp_path, replace, message):
    with pytest.raises(BuildError, match=message):
        load_plant_spec(_ball_folder(tmp_path, replace))


@pytest.mark.parametrize("version", [2, 3])
def test_a_model_exchange_build_declares_its_states_derivatives_and_event_indicators(ball_fmu, stiff_fmu, version):
    from fmpy import read_model_description

    ball = read_model_description(str(ball_fmu[version]))
    assert ball.coSimulation is None and ball.modelExchange.modelIdentifier == "ball"
    assert ball.numberOfContinuousStates == 2 and ball.numberOfEventIndicators == 1
    derivatives = [unknown.variable for unknown in ball.derivatives]
    assert [d.derivative.name for d in derivatives] == ["h", "v"]
    assert [d.name for d in derivatives] == ["der(h)", "der(v)"] and [d.unit for d in derivatives] == ["m/s", "m/s2"]
    stiff = read_model_description(str(stiff_fmu[version]))
    assert stiff.coSimulation is not None and stiff.modelExchange is not None


@pytest.mark.parametrize(
    ("replace", "message"),
    [
        (('start = "mode:"', 'start = "say \\"hi\\""'), r"a String starts at printable ASCII text"),
        (('start = "mode:"', 'start = "mode:"\nsize = 2'), r"variable\[1\]\.size: a String variable is one text"),
        (('start = "mode:"', 'start = "mode:"\nunit = "m"'), r"variable\[1\]\.unit: a String variable is one text"),
    ],
)
def test_string_variables_are_checked(tmp_path, replace, message):
    plant = tmp_path / "text"
    shutil.copytree(ROOT / "tests" / "fmus" / "text", plant)
    text = (plant / "fmu.toml").read_text()
    assert replace[0] in text
    (plant / "fmu.toml").write_text(text.replace(*replace, 1))
    with pytest.raises(BuildError, match=message):
        load_plant_spec(plant)


def test_a_plant_file_is_parsed_once_per_content_and_each_reader_gets_its_own_copy(tmp_path):
    """The parse is cached by the file's modification time and size: an edit is read, a caller's change
    to what it got reaches neither the cache nor the next caller."""
    import os

    from cosim.fmubuild import _read_toml

    path = tmp_path / "robot.toml"
    path.write_text("[robot]\nname = 'a'\n")
    first = _read_toml(path)
    first["robot"]["name"] = "changed by a caller"
    assert _read_toml(path) == {"robot": {"name": "a"}}
    path.write_text("[robot]\nname = 'b'\n")  # same size: the new time tells it apart
    stat = path.stat()
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))
    assert _read_toml(path) == {"robot": {"name": "b"}}
    path.write_text("[robot]\nname = 'longer'\n")
    assert _read_toml(path) == {"robot": {"name": "longer"}}
