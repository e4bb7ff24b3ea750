"""Study files: strict validation with messages naming file, key and the fix."""

from __future__ import annotations

import re
import shutil

import numpy as np
import pytest

from cosim.errors import StudyError
from cosim.runner import run_study
from cosim.study import load_study

from .conftest import ROOT, STUDIES

BASE = """
[study]
duration = 0.2
step = 0.001

[plant]
fmu = "msd"
parameters = { m = 1.0 }

[blocks.ref]
type = "Sine"
parameters = { amplitude = 0.1, unit = "m" }

[blocks.ctrl]
type = "PID"
period = 2
parameters = { kp = 50.0, unit_in = "m", unit_out = "N" }

[wires]
"ctrl.r" = "ref.y"
"ctrl.y" = "plant.x"
"plant.F" = "ctrl.u"

[metrics.err]
kind = "rms"
signal = "ctrl.e"
"""


def _study(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _rejects(tmp_path, text, message, build=False):
    path = _study(tmp_path, text)
    with pytest.raises(StudyError, match=message) as info:
        study = load_study(path)
        if build:
            run = run_study(study, tmp_path / "out", progress=False)
            raise run.exception
    assert str(path) in str(info.value)


def test_the_base_study_runs(tmp_path):
    run = run_study(load_study(_study(tmp_path, BASE)), tmp_path / "out", progress=False)
    assert run.error is None and run.status == "ok"
    assert run.cases["default"].metrics["err"] > 0


def test_unknown_key_names_the_closest(tmp_path):
    _rejects(
        tmp_path, BASE.replace("duration =", "durration ="), r"study.durration: unknown key; did you mean 'duration'"
    )


def test_wrong_type_says_what_was_expected(tmp_path):
    _rejects(
        tmp_path, BASE.replace("duration = 0.2", 'duration = "0.2"'), r"study.duration: expected a number, got str"
    )


def test_missing_required_key(tmp_path):
    _rejects(tmp_path, BASE.replace("step = 0.001", ""), r"study.step: required key is missing")


def test_wire_to_a_missing_block(tmp_path):
    _rejects(
        tmp_path,
        BASE.replace('"ctrl.r" = "ref.y"', '"ctrl.r" = "reff.y"'),
        r"wires: wire endpoint reff.y: no block named 'reff'; did you mean 'ref'",
        build=True,
    )


def test_wire_to_a_port_that_does_not_exist(tmp_path):
    _rejects(
        tmp_path,
        BASE.replace('"plant.F" = "ctrl.u"', '"plant.f" = "ctrl.u"'),
        r"block 'plant' has no input 'f'; did you mean 'F'",
        build=True,
    )


def test_fmu_variable_that_does_not_exist(tmp_path):
    _rejects(
        tmp_path,
        BASE.replace("m = 1.0", "mass = 1.0"),
        r"plant: FMU msd\S*.fmu has no variable 'mass'; valid names: ",
        build=True,
    )


def test_unknown_block_type_and_parameter(tmp_path):
    _rejects(
        tmp_path,
        BASE.replace('type = "PID"', 'type = "PIDD"'),
        r"blocks.ctrl.type: unknown block type 'PIDD'; did you mean 'PID'",
        build=True,
    )
    _rejects(
        tmp_path,
        BASE.replace("kp = 50.0", "kpp = 50.0"),
        r"blocks.ctrl.parameters.kpp: PID has no parameter 'kpp'; did you mean 'kp'",
        build=True,
    )


def test_unknown_plant_name(tmp_path):
    _rejects(
        tmp_path,
        BASE.replace('fmu = "msd"', 'fmu = "mds"'),
        r"plant.fmu: no plant named 'mds'; did you mean 'msd'",
        build=True,
    )


def test_metric_on_a_signal_that_is_not_recorded(tmp_path):
    _rejects(
        tmp_path,
        BASE.replace('signal = "ctrl.e"', 'signal = "ctrl.ee"'),
        r"metrics.err.signal: 'ctrl.ee' is not a recorded signal; did you mean 'ctrl.e'",
        build=True,
    )


def test_fmu_only_keys_are_rejected_on_python_blocks(tmp_path):
    _rejects(
        tmp_path,
        BASE.replace('type = "Sine"', 'type = "Sine"\nfmi_version = 2'),
        r"blocks.ref.fmi_version: only FMU blocks take this key",
    )


def test_cases_override_settings_and_comparisons_are_checked(tmp_path):
    text = (
        BASE
        + """
[cases.soft.blocks.ctrl.parameters]
kp = 5.0
[cases.stiff]
description = "as given"
[comparisons]
ratio = "soft.err / stiff.err"
"""
    )
    study = load_study(_study(tmp_path, text))
    assert [c.name for c in study.cases] == ["soft", "stiff"]
    soft = next(b for b in study.case("soft").blocks if b.name == "ctrl")
    assert soft.parameters["kp"] == 5.0 and soft.parameters["unit_in"] == "m" and soft.period == 2
    run = run_study(study, tmp_path / "out", progress=False)
    m = run.cases
    assert run.comparisons["ratio"] == pytest.approx(m["soft"].metrics["err"] / m["stiff"].metrics["err"])
    assert run.comparisons["ratio"] > 1.0
    _rejects(
        tmp_path,
        text.replace("soft.err / stiff.err", "soft.err / stif.err"),
        r"comparisons.ratio: no case named 'stif'; did you mean 'stiff'",
    )
    _rejects(
        tmp_path,
        text.replace("[cases.soft.blocks.ctrl.parameters]", "[cases.soft.blocs.ctrl.parameters]"),
        r"cases.soft.blocs: unknown key; did you mean 'blocks'",
    )


def test_settings_from_the_command_line(tmp_path):
    study = load_study(_study(tmp_path, BASE), ["plant.parameters.m=2.5", "study.duration=0.1"])
    plant = next(b for b in study.cases[0].blocks if b.name == "plant")
    assert plant.parameters["m"] == 2.5 and study.cases[0].duration == 0.1
    with pytest.raises(StudyError, match="expected key=value"):
        load_study(_study(tmp_path, BASE), ["plant.parameters.m"])


def test_invalid_toml_names_the_file(tmp_path):
    _rejects(tmp_path, BASE + "\n[study\n", r"not valid TOML")


def test_the_shipped_studies_load():
    for path in STUDIES.glob("*.toml"):
        assert load_study(path).cases


def test_block_type_by_import_path_and_fmu_start_values(tmp_path):
    text = BASE.replace('type = "Sine"', 'type = "tests.helpers:Clock"').replace(
        'parameters = { amplitude = 0.1, unit = "m" }', ""
    )
    text = (
        text.replace('"ctrl.r" = "ref.y"', '"ctrl.r" = "zero.y"')
        + """
[blocks.zero]
type = "Constant"
parameters = { value = 0.0, unit = "m" }
"""
    )
    text = text.replace("parameters = { m = 1.0 }", "parameters = { m = 1.0, x0 = 0.05 }\nstart = { F = 0.0 }")
    run = run_study(load_study(_study(tmp_path, text)), tmp_path / "out", progress=False)
    assert run.error is None, run.error
    assert run.cases["default"].metrics["err"] > 0.01  # the controller pulls x from 0.05 m back to 0


def test_start_values_are_not_parameters(tmp_path):
    _rejects(
        tmp_path,
        BASE.replace("parameters = { m = 1.0 }", "parameters = { F = 1.0 }"),
        r"'F' of FMU \S+ is a variable of causality input; it cannot be set as a parameter",
        build=True,
    )


def test_html_report(tmp_path):
    text = BASE + '\n[report]\nformat = "html"\nsignals = ["plant.x"]\n'
    run = run_study(load_study(_study(tmp_path, text)), tmp_path / "out", progress=False)
    page = (tmp_path / "out" / "report.html").read_text()
    assert run.error is None and '<img src="data:image/svg+xml;base64,' in page  # embedded: one file
    assert "<figcaption>plant.x</figcaption>" in page and "<table>" in page and "<pre>| case" not in page


def test_metric_windows_and_report_options_are_checked(tmp_path):
    windowed = BASE + "every = 0.0\n"
    _rejects(tmp_path, windowed, r"metrics\.err\.every: must be > 0")
    _rejects(
        tmp_path, BASE + '\n[report]\nunits = { m = "furlong" }\n', r"report\.units\.m: cannot show 'm' in 'furlong'"
    )
    _rejects(tmp_path, BASE + '\n[report]\nunits = { K = "degC" }\n', r"report\.units\.K: .*without offsets")
    _rejects(tmp_path, BASE + '\n[report]\npaths = [["a.x[0]"]]\n', r"report\.paths\[0\]: expected a pair")
    accepted = load_study(_study(tmp_path, BASE + '\n[report]\nunits = { m = "mm", "rad/s" = "deg/s" }\n', "ok.toml"))
    from cosim.report import _display

    assert _display("m", accepted.report_units)[1] == 1000.0
    assert _display("rad/s", accepted.report_units)[1] == pytest.approx(180 / np.pi)


def test_metric_norm_and_windows(tmp_path):
    text = (
        BASE
        + """
[metrics.err_windows]
kind = "max_abs"
signal = "ctrl.e"
norm = true
every = 0.05
"""
    )
    run = run_study(load_study(_study(tmp_path, text)), tmp_path / "out", progress=False)
    assert run.error is None
    values = run.cases["default"].metrics["err_windows"]
    assert len(values) == 4  # rows 0 to 0.2 s in windows [0, 0.05), ..., [0.15, 0.2)
    from cosim.recorder import load_log

    log = load_log(run.logs["default"])
    first = log.t < 0.05 - 1e-12
    assert values[0] == pytest.approx(float(np.max(np.abs(log["ctrl.e"][first]))))


def test_metric_fraction_from_the_first_row_above(tmp_path):
    text = (
        BASE
        + """
[metrics.positive_share]
kind = "fraction"
signal = "ctrl.e"
above = 0.0
from_first = true
"""
    )
    run = run_study(load_study(_study(tmp_path, text)), tmp_path / "out", progress=False)
    assert run.error is None
    from cosim.recorder import load_log

    log = load_log(run.logs["default"])
    above = log["ctrl.e"] > 0.0
    expected = float(np.mean(above[np.flatnonzero(above)[0] :]))
    assert run.cases["default"].metrics["positive_share"] == pytest.approx(expected)


def test_steady_distance_is_the_longest_stretch_within_the_band(tmp_path):
    """A "speed" of 0.1 sin(2 pi t) is within 10 % of 0.1 while sin >= 0.9, a stretch that covers
    (0.1 / 2 pi) 2 cos(asin 0.9) of distance; of the 1.5 s run's two peaks, the second is whole."""
    text = (
        BASE.replace("duration = 0.2", "duration = 1.5")
        + """
[metrics.steady]
kind = "steady_distance"
signal = "ref.y"
target = 0.1
band = 0.1
[metrics.first_element]
kind = "max"
signal = "ref.y"
elements = [0]
"""
    )
    run = run_study(load_study(_study(tmp_path, text)), tmp_path / "out", progress=False)
    assert run.error is None
    expected = 0.1 / (2 * np.pi) * 2 * np.cos(np.arcsin(0.9))
    assert run.cases["default"].metrics["steady"] == pytest.approx(expected, rel=2e-2)  # 1 ms rows at the edges
    assert run.cases["default"].metrics["first_element"] == pytest.approx(0.1, rel=1e-4)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ('kind = "steady_distance"\nsignal = "ref.y"\n', "target"),
        ('kind = "steady_distance"\nsignal = "ref.y"\ntarget = 1.0\nband = 1.5\n', "band"),
        ('kind = "rms"\nsignal = "ref.y"\ntarget = 1.0\n', "only a steady_distance"),
        ('kind = "rms"\nsignal = "ref.y"\nelements = [3]\n', "elements"),
        ('kind = "rms"\nsignal = "ref.y"\nelements = []\n', "elements"),
    ],
)
def test_bad_steady_distance_and_elements_keys_are_refused_before_running(tmp_path, extra, message):
    from cosim.runner import FmuFiles, build_case

    study_path = _study(tmp_path, BASE + "[metrics.bad]\n" + extra)
    with pytest.raises(StudyError, match=message) as caught:
        study = load_study(study_path)
        build_case(study, study.case("default"), FmuFiles(study))
    assert "metrics.bad" in str(caught.value)


def test_a_study_extends_another_and_its_identity_covers_both(tmp_path):
    from cosim.study import load_study

    base = tmp_path / "base.toml"
    base.write_text((STUDIES / "msd_pd.toml").read_text())
    child = tmp_path / "child.toml"
    child.write_text(
        '[study]\nextends = "base.toml"\nname = "child"\nduration = 4.0\n[plant]\nparameters = { m = 3.0 }\n'
    )
    study = load_study(child)
    assert study.name == "child" and study.extends == (base.resolve(),)
    case = study.case("pd")
    assert case.duration == 4.0 and case.step == 0.001  # own value, inherited value
    plant = next(b for b in case.blocks if b.name == "plant")
    assert plant.parameters["m"] == 3.0 and plant.parameters["k"] == 4.0  # tables merge key by key
    assert study.folders == (tmp_path, tmp_path)
    first = study.sha256
    base.write_text(base.read_text().replace("k = 4.0", "k = 5.0"))
    assert load_study(child).sha256 != first  # editing the base changes it
    loop = tmp_path / "loop.toml"
    loop.write_text('[study]\nextends = "loop.toml"\nduration = 1.0\nstep = 0.1\n')
    with pytest.raises(StudyError, match="extends itself"):
        load_study(loop)
    orphan = tmp_path / "orphan.toml"
    orphan.write_text('[study]\nextends = "missing.toml"\n')
    with pytest.raises(StudyError, match="no study file .*missing.toml"):
        load_study(orphan)


def test_a_base_studys_relative_fmu_path_means_the_file_next_to_the_base(tmp_path):
    from cosim.fmubuild import build_fmu

    from .conftest import ROOT

    base_folder, child_folder = tmp_path / "lab" / "studies", tmp_path / "elsewhere"
    base_folder.mkdir(parents=True)
    child_folder.mkdir()
    build_fmu(ROOT / "fmus" / "msd", out_dir=tmp_path / "lab" / "plants")  # lab/plants/msd.fmu
    text = (STUDIES / "msd_pd.toml").read_text().replace('fmu = "msd"', 'fmu = "../plants/msd.fmu"')
    assert '"../plants/msd.fmu"' in text
    (base_folder / "base.toml").write_text(text)
    child = child_folder / "child.toml"
    child.write_text(f'[study]\nextends = "{base_folder / "base.toml"}"\nduration = 2.5\n')
    plant = next(b for b in load_study(child).case("pd").blocks if b.name == "plant")
    assert (child_folder / plant.fmu).resolve() == (tmp_path / "lab" / "plants" / "msd.fmu").resolve()
    run = run_study(load_study(child), tmp_path / "out", progress=False, report=False)
    assert run.error is None, run.error


def test_a_plant_folder_path_is_relative_to_the_study_and_built(tmp_path, monkeypatch):
    """``fmu = "../plants/mymsd"`` names a plant folder beside the study's folder, whatever the current
    directory; the result equals the shipped plant's (same sources)."""
    import shutil

    from .conftest import ROOT

    shutil.copytree(ROOT / "fmus" / "msd", tmp_path / "lab" / "plants" / "mymsd")
    (tmp_path / "lab" / "studies").mkdir()
    text = (STUDIES / "msd_pd.toml").read_text().replace('fmu = "msd"', 'fmu = "../plants/mymsd"')
    study = tmp_path / "lab" / "studies" / "s.toml"
    study.write_text(text)
    monkeypatch.chdir(tmp_path)
    own = run_study(load_study(study, ["study.duration=2.5"]), tmp_path / "own", ["pd"], progress=False, report=False)
    assert own.error is None, own.error
    shipped = run_study(
        load_study(STUDIES / "msd_pd.toml", ["study.duration=2.5"]), tmp_path / "shipped", ["pd"], progress=False
    )
    assert own.cases["pd"].metrics == shipped.cases["pd"].metrics


def test_an_extending_study_drops_a_base_audit_and_compares_windows_per_element(tmp_path):
    """``enabled = false`` removes a base audit (and must be a boolean); a comparison of two per-window
    metrics is per window, per element."""
    base = (
        BASE
        + """
[audits.plant_energy]
kind = "energy_balance"
stored = "plant.E"
supplied = "plant.W"
dissipated = "plant.D"

[metrics.err_windows]
kind = "rms"
signal = "ctrl.e"
every = 0.05

[cases.a]
[cases.b]
[cases.b.blocks.ctrl.parameters]
kp = 100.0

[comparisons]
ratio = "a.err_windows / b.err_windows"
"""
    )
    _study(tmp_path, base, "base.toml")
    ran = run_study(load_study(tmp_path / "base.toml"), tmp_path / "base_out", progress=False)
    assert ran.error is None and "plant_energy" in ran.audits["a"]
    child = _study(tmp_path, '[study]\nextends = "base.toml"\n[audits.plant_energy]\nenabled = false\n', "child.toml")
    study = load_study(child)
    assert "plant_energy" not in study.case("a").audits
    run = run_study(study, tmp_path / "out", progress=False)
    assert run.error is None
    a, b = (run.cases[c].metrics["err_windows"] for c in ("a", "b"))
    assert run.comparisons["ratio"] == pytest.approx([x / y for x, y in zip(a, b, strict=True)])
    _rejects(
        tmp_path,
        base + '[audits.other]\nkind = "energy_balance"\nstored = "plant.E"\nsupplied = "plant.W"\n'
        'dissipated = "plant.D"\nenabled = "no"\n',
        "audits.other.enabled: expected true or false",
    )


def _own_plant_study(tmp_path, robot_refs: dict[str, str]):
    """A study in its own folder with its own plant, myarm (the WAM's robot file under another name)."""
    folder = tmp_path / "project"
    plant = folder / "fmus" / "myarm"
    plant.mkdir(parents=True)
    shutil.copyfile(ROOT / "fmus" / "wam4" / "robot.toml", plant / "robot.toml")
    (plant / "fmu.toml").write_text('[model]\nextends = "arm"\nidentifier = "myarm"\ndata = "robot.toml"\n')
    blocks = "".join(f'[blocks.{b}.parameters]\nrobot = "{ref}"\n' for b, ref in robot_refs.items())
    study = folder / "study.toml"
    study.write_text(
        f'[study]\nextends = "{STUDIES / "wam_pd_sine.toml"}"\nduration = 1.5\n[plant]\nfmu = "myarm"\n{blocks}'
    )
    return study


@pytest.mark.slow
def test_a_study_with_its_own_plant_folder_gives_its_blocks_that_robot(tmp_path):
    """The blocks' robot is found as the plant is: by name in the study's fmus/, or by a path relative to
    the study file (not to the current directory), and the run is the WAM's, number for number."""
    study = _own_plant_study(tmp_path, {"trajectory": "myarm", "sensing": "fmus/myarm/robot.toml", "motors": "myarm"})
    own = run_study(load_study(study), tmp_path / "own", progress=False, report=False)
    assert own.error is None, own.error
    wam = run_study(
        load_study(STUDIES / "wam_pd_sine.toml", ["study.duration=1.5"]), tmp_path / "wam", progress=False, report=False
    )
    assert own.cases["default"].metrics == wam.cases["default"].metrics


def test_a_block_robot_that_leads_nowhere_names_the_study_key(tmp_path):
    for i, (refs, message) in enumerate(
        (
            ({"trajectory": "myarmm"}, r"blocks.trajectory.parameters.robot: no plant named 'myarmm'.*myarm"),
            ({"sensing": "fmus/myarm/robt.toml"}, r"blocks.sensing.parameters.robot: no file .*robt.toml"),
        )
    ):
        study = _own_plant_study(tmp_path / str(i), refs)
        run = run_study(load_study(study), tmp_path / f"out{i}", progress=False, report=False)
        assert run.exit_code == 2 and re.search(message, str(run.error)), run.error
        assert run.cases == {}


_BESIDE = '''
from cosim.block import Block, Port


class Source(Block):
    """A constant reference of {value} m: which file was imported shows in the run's error."""

    feedthrough = False
    outputs = (Port("y", 1, "m"),)

    def output(self, t, u, y):
        y.y[0] = {value}
'''


def test_a_block_module_beside_its_study_is_imported_from_there_each_study_its_own(tmp_path):
    """type = "module:Class" finds module.py in the study's folder, no PYTHONPATH; a second study in
    another folder with a module of the same name gets its own."""
    import os
    import sys

    assert str(tmp_path) not in sys.path and "PYTHONPATH" not in os.environ
    results = []
    for folder, value in (("a", 0.05), ("b", -0.02)):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "local_blocks.py").write_text(_BESIDE.format(value=value))
        text = BASE.replace('type = "Sine"', 'type = "local_blocks:Source"').replace(
            'parameters = { amplitude = 0.1, unit = "m" }', ""
        )
        study = load_study(_study(tmp_path / folder, text))
        run = run_study(study, tmp_path / folder / "out", progress=False, report=False)
        assert run.error is None, run.error
        results.append(float(np.ravel(run.log("default")["ref.y"])[-1]))
    assert results == [0.05, -0.02]
    assert "local_blocks" not in sys.path  # nothing left on the path


def test_a_module_that_is_not_beside_the_study_says_where_it_was_looked_for(tmp_path):
    text = BASE.replace('type = "Sine"', 'type = "nowhere_blocks:Source"')
    _rejects(tmp_path, text, r"could not be imported: No module named 'nowhere_blocks' \(looked in .*, then sys.path\)",
             build=True)  # fmt: skip


def test_extends_that_changes_a_blocks_type_takes_none_of_its_parameters(tmp_path):
    """The base's Sine parameters (amplitude) mean nothing to a Constant: neither an extending file nor
    a case that makes the block a Constant carries them over."""
    _study(tmp_path, BASE, "base.toml")
    constant = '[blocks.ref]\ntype = "Constant"\nparameters = { value = 0.05, unit = "m" }\n'
    study = load_study(_study(tmp_path, '[study]\nextends = "base.toml"\n' + constant))
    case_level = BASE + constant.replace("[blocks.ref]", "[cases.constant.blocks.ref]") + "[cases.sine]\n"
    by_case = load_study(_study(tmp_path, case_level, "cases.toml"))
    for case in (study.cases[0], by_case.case("constant")):
        (ref,) = [b for b in case.blocks if b.name == "ref"]
        assert ref.type == "Constant" and dict(ref.parameters) == {"value": 0.05, "unit": "m"}
    (sine,) = [b for b in by_case.case("sine").blocks if b.name == "ref"]
    assert sine.type == "Sine" and dict(sine.parameters) == {"amplitude": 0.1, "unit": "m"}
    run = run_study(study, tmp_path / "out", progress=False, report=False)
    assert run.error is None, run.error
