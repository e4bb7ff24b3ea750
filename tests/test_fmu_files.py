"""FMU files rejected before anything runs: each with its message and exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cosim.errors import FmuLoadError
from cosim.fmu import open_fmu


def _rewrite(src: Path, dst: Path, drop=lambda name: False, replace=None, extra=()):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            if drop(item.filename):
                continue
            data = zin.read(item)
            if replace and item.filename in replace:
                data = replace[item.filename](data)
            zout.writestr(item.filename, data)
        for name, data in extra:
            zout.writestr(name, data)
    return dst


def _break_xml(data: bytes) -> bytes:
    return data.replace(b"<ModelVariables>", b"<ModelVars>")


def _scheduled_only(data: bytes) -> bytes:
    """FMI 3 with Scheduled Execution as its only interface."""
    import re

    return re.sub(rb"<CoSimulation\b[^>]*/>", b'<ScheduledExecution modelIdentifier="msd"/>', data, count=1)


def _other_platform(src, dst):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            name = item.filename
            if name.startswith("binaries/"):
                name = "binaries/win64/" + name.rsplit("/", 1)[1].replace(".so", ".dll")
            zout.writestr(name, zin.read(item))
    return dst


CASES = {
    "missing": (lambda src, tmp: tmp / "absent.fmu", "FMU not found"),
    "not a zip": (lambda src, tmp: _write(tmp / "text.fmu", b"hello"), "is not an FMU: it is not a zip archive"),
    "no model description": (
        lambda src, tmp: _rewrite(src, tmp / "nomd.fmu", drop=lambda n: n == "modelDescription.xml"),
        "has no modelDescription.xml",
    ),
    "invalid model description": (
        lambda src, tmp: _rewrite(src, tmp / "badmd.fmu", replace={"modelDescription.xml": _break_xml}),
        "invalid modelDescription.xml",
    ),
    "binary for another platform": (
        lambda src, tmp: _other_platform(src, tmp / "win.fmu"),
        r"no binary for this platform \(x86_64-linux/msd.so\); the FMU has binaries for: win64",
    ),
    "zip slip": (
        lambda src, tmp: _rewrite(src, tmp / "slip.fmu", extra=[("../../evil.txt", b"x")]),
        "zip entry '../../evil.txt' would be extracted outside the extraction folder",
    ),
    "scheduled execution only": (
        lambda src, tmp: _rewrite(src, tmp / "se.fmu", replace={"modelDescription.xml": _scheduled_only}),
        r"neither co-simulation nor model exchange \(scheduled execution only\)",
    ),
    "absolute entry": (
        lambda src, tmp: _rewrite(src, tmp / "abs.fmu", extra=[("/etc/evil.txt", b"x")]),
        "zip entry '/etc/evil.txt' would be extracted outside",
    ),
}


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


@pytest.mark.parametrize("case", list(CASES))
def test_bad_fmu_is_rejected_with_a_clear_message(case, msd_fmu, tmp_path):
    make, message = CASES[case]
    path = make(msd_fmu[3], tmp_path)
    with pytest.raises(FmuLoadError, match=message):
        open_fmu(path)
    assert not (tmp_path.parent / "evil.txt").exists()


@pytest.mark.parametrize("case", list(CASES))
def test_bad_fmu_gives_exit_code_2_from_run_and_validate(case, msd_fmu, tmp_path):
    make, message = CASES[case]
    path = make(msd_fmu[3], tmp_path)
    study = tmp_path / "study.toml"
    study.write_text(
        f'[study]\nduration = 0.1\nstep = 0.001\n[plant]\nfmu = "{path}"\n'
        '[blocks.u]\ntype = "Constant"\nparameters = { value = 0.0 }\n'
        '[wires]\n"plant.F" = "u.y"\n'
    )
    run = ["run", str(study), "--out", str(tmp_path / "out"), "--quiet"]
    for args in (run, ["fmu", "validate", str(path)]):
        done = subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True, text=True)
        assert done.returncode == 2, done.stderr
        assert "cosim: error:" in done.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["error"]
    assert not (tmp_path / "out" / "default").exists()  # nothing ran


def test_an_fmi3_array_of_no_elements_is_refused_clearly(msd_fmu, tmp_path):
    """FMI 3 arrays are ports of their size (tests/test_fmu_types.py); one of zero elements cannot be."""
    from cosim import FmuBlock

    def arrayed(data: bytes) -> bytes:
        text = data.decode()
        start = text.index('<Float64 name="x"')
        end = text.index("/>", start)
        return (text[:end] + '>\n      <Dimension start="0"/>\n    </Float64>' + text[end + 2 :]).encode()

    path = _rewrite(msd_fmu[3], tmp_path / "arr.fmu", replace={"modelDescription.xml": arrayed})
    with pytest.raises(FmuLoadError, match="'x': an array with a dimension of 0 elements"):
        FmuBlock("plant", path)


def test_an_fmu_that_would_extract_past_the_cap_is_refused_before_extracting(msd_fmu, tmp_path, monkeypatch):
    """A small archive that inflates far beyond itself (here 8 MiB of zeros in about 8 kB) against
    a 4 MiB cap: refused, naming the sizes and the setting, nothing extracted."""
    bomb = _rewrite(msd_fmu[3], tmp_path / "bomb.fmu")
    with zipfile.ZipFile(bomb, "a", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("resources/zeros.bin", bytes(8 << 20))
    assert bomb.stat().st_size < 1 << 20
    monkeypatch.setenv("COSIM_FMU_MAX_BYTES", str(4 << 20))
    with pytest.raises(FmuLoadError, match=r"would extract to 8\.\d MiB, over the 4 MiB cap.*COSIM_FMU_MAX_BYTES"):
        open_fmu(bomb)
    monkeypatch.setenv("COSIM_FMU_MAX_BYTES", str(16 << 20))
    open_fmu(bomb).close()  # under a larger cap it opens
    monkeypatch.setenv("COSIM_FMU_MAX_BYTES", "lots")
    with pytest.raises(FmuLoadError, match="COSIM_FMU_MAX_BYTES must be a whole number"):
        open_fmu(bomb)


def test_a_validation_verdict_is_kept_per_fmu_content(msd_fmu, tmp_path, monkeypatch):
    """The first open of an FMU's bytes validates them and notes it; an FMU of other bytes is validated
    afresh (an invalid one refused though a valid one was noted), and a noted verdict is what skips it."""
    from cosim.cache import sha256_file, valid_fmus_dir

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert not valid_fmus_dir().exists()
    open_fmu(msd_fmu[3]).close()
    noted = list(valid_fmus_dir().iterdir())
    assert [p.name.split("-fmpy-")[0] for p in noted] == [sha256_file(msd_fmu[3])]
    open_fmu(msd_fmu[3]).close()  # opened again: the same verdict, no other
    assert list(valid_fmus_dir().iterdir()) == noted
    bad = _rewrite(msd_fmu[3], tmp_path / "bad.fmu", replace={"modelDescription.xml": _unknown_attribute})
    with pytest.raises(FmuLoadError, match="invalid modelDescription.xml"):
        open_fmu(bad)
    assert list(valid_fmus_dir().iterdir()) == noted  # no verdict for bytes that failed
    # A verdict is trusted for exactly its bytes: noted for the bad FMU, its schema check is skipped
    # (the XML still parses: only the schema rejects the attribute).
    (valid_fmus_dir() / noted[0].name.replace(sha256_file(msd_fmu[3]), sha256_file(bad))).touch()
    opened = open_fmu(bad)
    assert opened.model_description.modelName == "msd"
    opened.close()


def _unknown_attribute(data: bytes) -> bytes:
    """An attribute the FMI schema does not allow, in XML that still parses."""
    return data.replace(b"<ModelVariables>", b'<ModelVariables notInTheSchema="1">', 1)
