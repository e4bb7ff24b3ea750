"""Using the project beside other tools: exports read back by their readers, the Python API, the
block catalogue, the tools as subcommands, completion, notebook display and the wiring diagram."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from html.parser import HTMLParser

import numpy as np
import pytest

import cosim
from cosim.export import fmi_name

from .conftest import ROOT, STUDIES


def cosim_cli(*args):
    return subprocess.run([sys.executable, "-m", "cosim", *map(str, args)], capture_output=True, text=True, cwd=ROOT)


@pytest.fixture(scope="module")
def msd_run(tmp_path_factory):
    """The msd study, 2.5 s, both cases, run through the Python API."""
    out = tmp_path_factory.mktemp("msd") / "run"
    result = cosim.run(STUDIES / "msd_pd.toml", out, settings=["study.duration=2.5"], report=True)
    result.assert_ok()
    return result


def test_fmi_names_are_one_based_array_elements():
    assert fmi_name("plant.q[0]") == "plant.q[1]" and fmi_name("plant.q[11]") == "plant.q[12]"
    assert fmi_name("plant.x") == "plant.x"


def test_csv_export_reads_back_in_pandas_exactly_with_its_units(msd_run, tmp_path):
    import pandas as pd

    done = cosim_cli("export", msd_run.out_dir, "--format", "csv", "--case", "pd", "--out", tmp_path)
    assert done.returncode == 0, done.stderr
    frame = pd.read_csv(tmp_path / "pd.csv")
    log = msd_run.log("pd")
    header = {c.split(" [")[0]: c.split(" [")[1].rstrip("]") if " [" in c else "" for c in frame.columns}
    assert list(header)[:3] == ["time", "plant.x", "plant.v"] and header["time"] == "s" and header["plant.x"] == "m"
    assert np.array_equal(frame["time [s]"].to_numpy(), log.t)
    assert np.array_equal(frame["controller.u [N]"].to_numpy(), np.ravel(log["controller.u"]))


def test_mat_export_is_dymolas_result_format_with_units_in_the_descriptions(msd_run, tmp_path):
    from scipy.io import loadmat

    cosim_cli("export", msd_run.out_dir, "--format", "mat", "--out", tmp_path)
    mat = loadmat(tmp_path / "pd.mat")
    assert [s.strip() for s in mat["Aclass"]] == ["Atrajectory", "1.1", "", "binNormal"]
    names = [s.strip() for s in mat["name"]]
    descriptions = [s.strip() for s in mat["description"]]
    log = msd_run.log("pd")
    assert names[0] == "time" and mat["data_2"].shape == (len(log), len(names))
    x = names.index("plant.x")
    assert descriptions[x] == "[m]" and np.array_equal(mat["data_2"][:, x], np.ravel(log["plant.x"]))
    column = mat["dataInfo"][x]
    assert column[0] == 2 and column[1] == x + 1  # in data_2, at its 1-based column


def test_parquet_export_keeps_each_columns_unit_and_to_pandas_has_a_time_index(msd_run, tmp_path):
    import pyarrow.parquet as pq

    from cosim.export import export_run

    (path,) = export_run(msd_run.out_dir, "parquet", tmp_path, ["p"])
    table = pq.read_table(path)
    assert table.schema.names[0] == "time" and table.schema.field("plant.v").metadata[b"unit"] == b"m/s"
    frame = msd_run.log("p").to_pandas()
    assert (
        frame.index.name == "time" and frame.attrs["units"]["plant.v"] == "m/s" and frame.attrs["units"]["time"] == "s"
    )
    assert np.array_equal(frame.index.to_numpy(), table.column("time").to_numpy())
    assert "t" in msd_run.log("p").to_pandas(time_index=False).columns


def test_polars_reads_the_parquet_export_with_its_units(msd_run, tmp_path):
    """polars keeps no field metadata: the units are also in the file's, which polars reads."""
    polars = pytest.importorskip("polars")
    from cosim.export import export_run

    (path,) = export_run(msd_run.out_dir, "parquet", tmp_path, ["pd"])
    frame = polars.read_parquet(path)
    units = json.loads(polars.read_parquet_metadata(path)["units"])
    assert frame.columns[0] == "time" and units["time"] == "s" and units["controller.u"] == "N"
    assert np.array_equal(frame["plant.x"].to_numpy(), np.ravel(msd_run.log("pd")["plant.x"]))


def test_export_names_a_bad_folder_case_or_format(msd_run, tmp_path):
    assert "not a result folder" in cosim_cli("export", tmp_path, "--format", "csv").stderr
    done = cosim_cli("export", msd_run.out_dir, "--format", "csv", "--case", "pid")
    assert done.returncode == 2 and "no log for case 'pid'" in done.stderr


def test_the_python_api_runs_a_study_from_a_dict_and_from_toml_text_alike(tmp_path):
    """The README's example: a study's tables changed in Python, run, its metrics and log read."""
    tables = tomllib.loads((STUDIES / "msd_pd.toml").read_text())
    tables["study"]["duration"] = 2.5
    tables["cases"] = {"pd": tables["cases"]["pd"]}
    tables.pop("comparisons")
    study = cosim.Study.from_dict(tables, folder=STUDIES)
    result = cosim.run(study, tmp_path / "dict", report=False)
    result.assert_ok()
    text = (STUDIES / "msd_pd.toml").read_text().replace("duration = 10.0", "duration = 2.5")
    again = cosim.run(cosim.Study.from_toml_string(text, folder=STUDIES), tmp_path / "text", ["pd"], report=False)
    assert result.case("pd").metrics == again.case("pd").metrics  # the same study, bit for bit
    assert result.log("pd")["plant.x"].shape == (1251,)


def test_a_study_from_text_names_itself_in_its_errors(tmp_path):
    with pytest.raises(cosim.StudyError, match=r"inline\.toml: study\.duration"):
        cosim.Study.from_toml_string('[study]\nduration = "long"\nstep = 0.001\n', tmp_path, "inline.toml")


def test_cosim_blocks_lists_every_registered_type_and_describes_each(tmp_path):
    from cosim.catalog import describe
    from cosim.registry import available

    done = cosim_cli("blocks")
    assert done.returncode == 0, done.stderr
    listed = [line.split()[0] for line in done.stdout.splitlines() if line and not line.startswith("cosim")]
    assert listed == available()
    for name in available():
        block = describe(name)  # every type: its parameters from the signature, its ports or why not
        assert block.parameters or block.inputs or block.outputs or block.ports_note
    sensing = json.loads(cosim_cli("blocks", "JointSensing", "--json").stdout)
    assert {p["name"]: p["default"] for p in sensing["parameters"]} == {
        "robot": "wam4", "bandwidth": 1000.0, "mode": "position"}  # fmt: skip
    assert sensing["inputs"][0] == {"name": "theta_m", "size": 4, "unit": "rad", "description": "measured motor angles"}
    assert "(rad/s)" in sensing["parameters"][1]["doc"]
    assert cosim_cli("blocks", "Nope").returncode == 2


def test_the_controllers_tools_are_cosim_subcommands_as_well_as_modules():
    done = cosim_cli("--help")
    assert all(name in done.stdout for name in ("tune-pd", "urdf", "parameters", "robot"))
    done = cosim_cli("parameters", "wam4")
    assert done.returncode == 0 and "37 base parameters" in done.stdout
    assert cosim_cli("tune-pd", "--help").stdout.startswith("usage: cosim tune-pd")
    module = subprocess.run([sys.executable, "-m", "controllers.tools.parameters", "wam4"], capture_output=True,
                            text=True, cwd=ROOT)  # fmt: skip
    assert module.stdout == done.stdout


def test_cosim_help_and_version_load_no_controllers_and_no_numba():
    code = "import sys\nfrom cosim.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
    code += "print(sorted(m for m in sys.modules if m.startswith(('controllers', 'numba'))))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert done.stdout.strip().splitlines()[-1] == "[]"


def test_completion_scripts_know_the_subcommands(tmp_path):
    bash = cosim_cli("completion", "bash").stdout
    assert all(word in bash for word in ("run", "blocks", "export", "tune-pd"))
    script = tmp_path / "cosim.bash"
    script.write_text(bash)
    assert subprocess.run(["bash", "-n", str(script)]).returncode == 0
    assert cosim_cli("completion", "zsh").stdout.startswith("#compdef cosim")


class _Tags(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags, self.text = [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)

    def handle_data(self, data):
        self.text.append(data)


def _html(obj) -> _Tags:
    parser = _Tags()
    parser.feed(obj._repr_html_())
    return parser


def test_a_log_a_study_and_a_result_show_as_tables_in_a_notebook(msd_run):
    log, study = msd_run.log("pd"), cosim.load_study(STUDIES / "msd_pd.toml")
    shown = _html(log)
    assert "table" in shown.tags and "plant.x" in shown.text and "1251 rows, t = 0 .. 2.5 s" in "".join(shown.text)
    assert repr(log) == "<Log of case pd: 1251 rows, 27 signals>"
    cells = _html(study).text
    assert {"p", "pd"} <= set(cells) and any("controller (PID)" in cell for cell in cells)
    result = _html(msd_run)
    assert "tracking_rms" in result.text and "plant_energy" in result.text and "pass" in result.text


def test_the_report_draws_the_wiring_that_ran(msd_run):
    report = (msd_run.out_dir / "report.md").read_text()
    chart = report.split("```mermaid\n")[1].split("```")[0]
    assert chart.startswith("flowchart LR")
    assert '-->|"y → r"| b_controller' in chart and 'b_controller -->|"u → F"| b_plant' in chart
    assert "b_audit" in chart  # the audits' monitor is part of the diagram that ran


def _readme_section(title: str) -> tuple[list[str], str]:
    """The shell commands and the Python example of a README section."""
    text = (ROOT / "README.md").read_text().split(f"## {title}\n", 1)[1].split("\n## ", 1)[0]
    shell = text.split("```sh\n", 1)[1].split("```", 1)[0]
    python = text.split("```python\n", 1)[1].split("```", 1)[0]
    return [line.split("  #")[0].strip() for line in shell.splitlines() if line.strip()], python


def test_the_readmes_use_it_with_other_tools_section_runs(tmp_path):
    """Every command of the section and its Python example, with results/ in a temporary folder."""
    import shlex

    commands, example = _readme_section("Use it with other tools")
    assert len(commands) == 9
    for command in commands:
        words = shlex.split(command.replace("results/", f"{tmp_path}/").replace("> cosim.bash", ""))
        assert words[0] == "cosim"
        done = cosim_cli(*words[1:])
        assert done.returncode == 0, f"{command}: {done.stderr}"
    assert (tmp_path / "msd" / "export" / "pd.csv").is_file() and (tmp_path / "msd" / "export" / "p.mat").is_file()
    assert (tmp_path / "adaptive.fmu").is_file() and (tmp_path / "msd-ssp" / "summary.json").is_file()
    code = example.replace('"results/', f'"{tmp_path}/').replace('"studies', f'"{STUDIES}')
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    rms, unit = done.stdout.split()
    assert 0 < float(rms) < 1e-2 and unit == "m"
