"""The layout the tree promises: no import circles, the engine never imports the controllers,
and every ``python -m`` command the README documents answers ``--help``."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import ROOT

PACKAGES = ("cosim", "controllers")


def module_files(root: Path, packages: tuple[str, ...]) -> dict[str, Path]:
    """Every module of ``packages`` under ``root`` by dotted name."""
    found = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def imports_of(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The project modules ``name`` imports anywhere in its file, lazy imports in functions included:
    a circle broken only by importing late is still a circle in the design."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    targets = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            targets.add(base)
            targets |= {f"{base}.{alias.name}" for alias in node.names}
    return {t for t in targets if t in modules and t != name}


def import_circles(root: Path, packages: tuple[str, ...] = PACKAGES) -> list[list[str]]:
    """The strongly connected groups of more than one module in the import graph (Tarjan)."""
    modules = module_files(root, packages)
    graph = {name: imports_of(name, path, modules) for name, path in modules.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                circles.append(sorted(group))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(graph)))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return circles


def test_no_import_circles_in_cosim_or_controllers():
    assert import_circles(ROOT) == []


def test_the_circle_check_finds_a_circle(tmp_path):
    """A defect trips it: a -> b -> c -> a through relative, absolute and lazy imports."""
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from .sub.b import f\n")
    (pkg / "sub" / "b.py").write_text("import pkg.c\n\ndef f():\n    pass\n")
    (pkg / "c.py").write_text("def g():\n    from . import a\n")
    (pkg / "d.py").write_text("from .a import f\n")
    assert import_circles(tmp_path, ("pkg",)) == [["pkg.a", "pkg.c", "pkg.sub.b"]]


def engine_imports_of(root: Path, engine: str = "cosim", forbidden: str = "controllers") -> dict[str, list[str]]:
    """The engine modules that import anything of ``forbidden``, with what they import."""
    modules = module_files(root, (engine, forbidden))
    found = {}
    for name, path in modules.items():
        if name.split(".")[0] == engine:
            bad = sorted(t for t in imports_of(name, path, modules) if t.split(".")[0] == forbidden)
            if bad:
                found[name] = bad
    return found


def test_the_engine_never_imports_the_controllers():
    assert engine_imports_of(ROOT) == {}


def test_the_engine_check_finds_an_engine_importing_the_controllers(tmp_path):
    for package in ("cosim", "controllers"):
        (tmp_path / package).mkdir()
        (tmp_path / package / "__init__.py").write_text("")
    (tmp_path / "controllers" / "blocks.py").write_text("X = 1\n")
    (tmp_path / "cosim" / "runner.py").write_text("def f():\n    from controllers.blocks import X\n")
    assert engine_imports_of(tmp_path) == {"cosim.runner": ["controllers.blocks"]}


def documented_commands() -> list[str]:
    """The ``python -m MODULE`` commands the README shows (pytest aside)."""
    text = (ROOT / "README.md").read_text()
    return sorted(set(re.findall(r"python -m ((?:cosim|controllers)(?:\.[a-z_]+)*)", text)))


def documented_cosim_commands() -> list[tuple[str, ...]]:
    """The ``cosim`` subcommands the README shows, in its shell blocks or inline (``run``, ``fmu build``, ...)."""
    text = (ROOT / "README.md").read_text()
    lines = "\n".join(re.findall(r"```sh\n(.*?)```", text, re.S)).splitlines()
    lines += re.findall(r"`(cosim [^`]+)`", text)
    found = set()
    for line in lines:
        match = re.search(r"(?:^|\s|/)cosim ((?:fmu )?[a-z]+)", line)
        if match:
            found.add(tuple(match[1].split()))
    return sorted(found)


@pytest.mark.parametrize("command", documented_cosim_commands(), ids=" ".join)
def test_each_documented_cosim_command_answers_help(command):
    done = subprocess.run(
        [sys.executable, "-m", "cosim", *command, "--help"], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert "usage:" in done.stdout


def test_the_readme_documents_the_tools():
    assert {
        "controllers.tools.tune_pd",
        "controllers.tools.parameters",
        "controllers.tools.urdf",
        "controllers.tools.robot",
        "controllers.tools.bench",
        "cosim.bench",
    } <= set(documented_commands())


@pytest.mark.parametrize("module", documented_commands())
def test_each_documented_command_answers_help(module):
    done = subprocess.run(
        [sys.executable, "-m", module, "--help"], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert "usage:" in done.stdout


def test_numba_compiles_outside_the_source_tree(tmp_path):
    """A compiled block function caches under the user cache, never beside its source, even when
    numba was imported before the controllers."""
    before = {*(ROOT / "controllers").rglob("*.nbi"), *(ROOT / "cosim").rglob("*.nbi")}
    env = {k: v for k, v in __import__("os").environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path)
    code = (
        "import numba, numpy as np\n"
        "from controllers.blocks.kernels import native\n"
        "v = [np.ones(2) for _ in range(6)]\n"
        "native().sinusoid(0.5, 6.28, v[0], v[1], v[2], 1.0, 0.0, 0.0, v[3], v[4], v[5])\n"
        "print(numba.config.CACHE_DIR)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env, timeout=300
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == str(tmp_path / "adaptive-cosim" / "numba")
    assert list((tmp_path / "adaptive-cosim" / "numba").rglob("native.sinusoid-*.nbi"))
    assert {*(ROOT / "controllers").rglob("*.nbi"), *(ROOT / "cosim").rglob("*.nbi")} == before


def test_the_package_list_names_every_package_of_the_tree():
    """pyproject lists the packages and plant folders (find cannot ship fmus/ as cosim.plants): a new
    package or plant must be in it, or a non-editable install goes without it."""
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    in_tree = {
        ".".join(init.parent.relative_to(ROOT).parts) for package in PACKAGES for init in (ROOT / package).rglob("*.py")
    }
    in_tree |= {
        ".".join(("cosim", "plants", *folder.relative_to(ROOT / "fmus").parts))
        for folder in [ROOT / "fmus", *(ROOT / "fmus").rglob("*")]
        if folder.is_dir()
    }  # each plant folder: setuptools installs data only from listed packages
    in_tree = {name for name in in_tree if "__pycache__" not in name}
    assert in_tree <= listed, f"add to pyproject's [tool.setuptools] packages: {sorted(in_tree - listed)}"


def _fresh_install(tmp_path: Path) -> Path:
    """The checkout's files (tracked and new, as a clean clone would have them) installed with
    ``pip install .`` (not editable) into a new virtual environment; its ``bin`` folder."""
    import shutil

    listed = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split("\0")
    source = tmp_path / "source"
    for name in filter(None, listed):
        if (ROOT / name).is_file():
            (source / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, source / name)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "-q", "--disable-pip-version-check", str(source)]
    done = subprocess.run(pip, capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-4000:]
    return venv / "bin"


@pytest.mark.slow
def test_a_non_editable_install_runs_the_studies(tmp_path):
    """``pip install .`` into a fresh venv: the plants ship with the package, build from there into an
    empty cache, and the mass-spring-damper and a WAM study run from another folder; the WAM's
    metrics equal those of this tree's run."""
    import json
    import os

    from cosim.runner import run_study
    from cosim.study import load_study

    bin_dir = _fresh_install(tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "COSIM_FMU_PATH")}
    env["COSIM_CACHE_DIR"] = str(tmp_path / "fmu-cache")  # empty: the installed sources are built
    where = subprocess.run(
        [str(bin_dir / "python"), "-c", "import cosim.fmubuild as b, controllers; print(b.shipped_plants())"],
        capture_output=True,
        text=True,
        cwd=elsewhere,
        env=env,
    )
    assert where.returncode == 0, where.stderr
    plants = Path(where.stdout.strip())
    assert plants.is_relative_to(tmp_path / "venv") and (plants / "arm" / "sources" / "multibody.c").is_file()
    for study in ("msd_pd", "wam_pd_sine"):
        run = [str(bin_dir / "cosim"), "run", str(tmp_path / "source" / "studies" / f"{study}.toml")]
        done = subprocess.run([*run, "--out", study, "--quiet"], capture_output=True, text=True, cwd=elsewhere, env=env)
        assert done.returncode == 0, done.stderr[-3000:]
    assert sorted(p.name for p in (tmp_path / "fmu-cache").glob("*.fmu"))  # built from the installed plants
    installed = json.loads((elsewhere / "wam_pd_sine" / "summary.json").read_text())
    here = run_study(load_study(ROOT / "studies" / "wam_pd_sine.toml"), tmp_path / "here", progress=False, report=False)
    assert {k: c["metrics"] for k, c in installed["cases"].items()} == {k: c.metrics for k, c in here.cases.items()}


def test_checking_a_study_does_not_load_the_compiled_controllers():
    """``cosim check`` builds every case's blocks, and ``cosim --help`` loads the CLI, without importing numba
    or the compiled recursion: the blocks compile their kernels when a run first calls them."""
    code = (
        "import sys\n"
        "from cosim.cli import main\n"
        "for argv in (['--help'], ['check', sys.argv[1]]):\n"
        "    try:\n"
        "        main(argv)\n"
        "    except SystemExit as exit:\n"
        "        assert not exit.code, exit.code\n"
        "print(sorted(m for m in sys.modules if m == 'numba' or m.endswith('.compiled') or m == 'matplotlib'))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(ROOT / "studies" / "fig5_joint_sine.toml")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "[]"


def test_a_run_of_the_engine_alone_loads_neither_numba_nor_matplotlib(tmp_path):
    """The msd study (an FMU, Python blocks, three audits, a report with nine figures): its audits'
    monitors are C (``csrc/cm_monitor.c``) and its figures SVG the engine writes (:mod:`cosim.plot`),
    so neither numba's first use nor matplotlib's import is paid by a run that needs neither."""
    code = (
        "import sys\n"
        "from cosim.cli import main\n"
        "status = main(['run', sys.argv[1], '--set', 'study.duration=2.5', '--out', sys.argv[2], '--quiet'])\n"
        "assert status == 0, status\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('numba', 'matplotlib', 'llvmlite')))\n"
    )
    args = [sys.executable, "-c", code, str(ROOT / "studies" / "msd_pd.toml"), str(tmp_path / "run")]
    done = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "[]"
    assert len(list((tmp_path / "run" / "plots").glob("*.svg"))) == 9
