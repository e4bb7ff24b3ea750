"""``cosim check``: a study's FMU interface verified before running, every problem named."""

from __future__ import annotations

import subprocess
import sys
import zipfile

import pytest

from cosim.check import check_study

from .conftest import ROOT, STUDIES


def _study(tmp_path, extra: str, name: str = "s.toml") -> str:
    path = tmp_path / name
    path.write_text(f'[study]\nextends = "{STUDIES / "msd_pd.toml"}"\nduration = 1.0\n{extra}\n')
    return str(path)


def _mapped_study(path, fmu, ports: str, hold_unit: str, watch_unit: str, wires: str):
    """The msd FMU under a port map, fed by a constant and read by a gain."""
    path.write_text(f"""[study]
duration = 1.0
step = 0.001
[plant]
fmu = "{fmu}"
[plant.ports]
{ports}
[blocks.hold]
type = "Constant"
parameters = {{ value = -1.0, unit = "{hold_unit}" }}
[blocks.watch]
type = "Gain"
parameters = {{ k = 1.0, unit_in = "{watch_unit}", unit_out = "{watch_unit}" }}
[wires]
{wires}
""")
    return path


def test_a_good_study_and_its_port_map_pass_and_are_described(tmp_path, msd_fmu):
    path = _mapped_study(
        tmp_path / "mapped.toml",
        msd_fmu[3],
        'push = { variable = "F", gain = -1.0 }\nposition = { variable = "x", unit = "mm" }',
        "N",
        "mm",
        '"plant.push" = "hold.y"\n"watch.u" = "plant.position"',
    )
    report = check_study(path)
    assert report.ok, report.problems
    text = "\n".join(report.lines)
    assert "push [N] = -1 x FMU 'F' (input, continuous)" in text
    assert "position [mm] = 1000 x FMU 'x' (output, continuous)" in text
    # the wire into a block taking m converts the map's mm back, and says so
    text = path.read_text()
    path.write_text(text.replace('unit_in = "mm"', 'unit_in = "m"'))
    report = check_study(path)
    assert report.ok and any(
        "plant.position -> watch.u converts 'mm' to 'm' (x 0.001)" in line for line in report.lines
    )
    # a unit that does not convert: named, with the wire
    path.write_text(text.replace('unit_in = "mm"', 'unit_in = "s"'))
    report = check_study(path)
    assert not report.ok and any("mm" in p and "watch.u" in p for p in report.problems), report.problems


@pytest.mark.parametrize(
    "extra,message",
    [
        ('[plant.ports]\nforce = "Force"', "ports.force: FMU .* has no input or output 'Force'"),
        ('[plant.ports]\nx = { variable = "x", unit = "s" }', "'x' is in 'm', which does not convert to 's'"),
        ('[blocks.reference.parameters]\nunit = "rad"', "unit"),
        ("[blocks.reference.parameters]\namplitude = [0.1, 0.2]", "size"),
        ('[wires]\n"plant.x" = "controller.u"', "block 'plant' has no input 'x'"),
        ('[plant]\nfmu = "no_such_plant"', "no_such_plant"),
    ],
)
def test_each_interface_problem_is_named(tmp_path, extra, message):
    report = check_study(_study(tmp_path, extra))
    assert not report.ok
    assert any(__import__("re").search(message, p) for p in report.problems), report.problems


def test_an_fmu_without_a_binary_for_this_platform_is_named(tmp_path, msd_fmu):
    stripped = tmp_path / "msd_no_binary.fmu"
    with zipfile.ZipFile(msd_fmu[3]) as src, zipfile.ZipFile(stripped, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item.filename))
    report = check_study(_study(tmp_path, f'[plant]\nfmu = "{stripped}"'))
    assert any("binary" in p and "platform" in p for p in report.problems), report.problems


def test_cli_check_exits_0_on_a_good_study_and_2_listing_problems(tmp_path):
    good = subprocess.run(
        [sys.executable, "-m", "cosim", "check", str(STUDIES / "plant_swap.toml")],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert good.returncode == 0, good.stderr
    assert "case rigid: 7 blocks" in good.stdout and "case full_fmi2" in good.stdout and good.stdout.endswith("ok\n")
    bad = subprocess.run(
        [sys.executable, "-m", "cosim", "check", _study(tmp_path, '[plant.ports]\nforce = "Force"')],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert bad.returncode == 2
    assert bad.stderr.count("cosim: problem:") == 2 and "case p:" in bad.stderr and "case pd:" in bad.stderr


def test_a_port_map_used_against_its_causality_is_named(tmp_path, msd_fmu):
    path = _mapped_study(
        tmp_path / "backwards.toml",
        msd_fmu[3],
        'push = "F"\nposition = "x"',
        "m",
        "N",
        '"plant.position" = "hold.y"\n"watch.u" = "plant.push"',
    )
    problems = check_study(path).problems
    assert any("maps FMU output 'x', but the study wires plant.position as an input" in p for p in problems)
    assert any("maps FMU input 'F', but the study reads plant.push as an output" in p for p in problems)
