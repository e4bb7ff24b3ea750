"""The ``cosim`` command line: run studies and build, inspect, validate FMUs.

Exit codes: 0 ok, 1 the run failed (FMU error, NaN, interrupt), 2 bad input
(study or FMU rejected before running).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
from pathlib import Path

from .errors import CosimError, InputError


def _move_aside(folder: Path) -> Path:
    """Rename a result folder to ``NAME.old``, ``NAME.old-2``...: ``--force`` keeps what it replaces."""
    target, n = folder.with_name(f"{folder.name}.old"), 1
    while target.exists():
        n += 1
        target = folder.with_name(f"{folder.name}.old-{n}")
    folder.rename(target)
    return target


def _output_folder(args: argparse.Namespace, study_name: str) -> Path:
    """Where ``cosim run`` writes: the default folder never refuses and never overwrites (a numbered
    sibling); ``--out`` must be a folder it can write; ``--force`` first moves its old results aside.

    Raises
    ------
    InputError
        For an ``--out`` that is a file or cannot be created or written.
    """
    default = args.out is None
    out = Path("results") / study_name if default else Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: is a file, not a folder")
    if args.force and out.is_dir() and any(out.iterdir()):
        print(f"cosim: moved the earlier results in {out} to {_move_aside(out)}", file=sys.stderr)
    elif default:
        from .runner import fresh_folder

        out = fresh_folder(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out {out}: cannot create the folder: {exc.strerror or exc}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise InputError(f"--out {out}: the folder is not writable")
    return out


def _run(args: argparse.Namespace) -> int:
    from .runner import run_study
    from .study import load_study

    if str(args.study).endswith(".ssp"):
        from .ssp import load_ssp

        study = load_ssp(args.study, args.set or [])
    else:
        study = load_study(args.study, args.set or [])
    cases = None if args.case is None else list(dict.fromkeys(args.case))  # each named case once, in order
    study.selected(cases)  # an unknown case is refused before any folder is made
    out = _output_folder(args, study.name)
    result = run_study(
        study,
        out,
        cases,
        progress=not args.quiet,
        profile=args.profile,
        check_contract=args.check_contract,
        check_disk=not args.ignore_disk_space,
        fused=False if args.no_fuse else None,
    )
    try:
        _print_result(args, result, out)
    except KeyboardInterrupt:
        pass  # everything is written: a Ctrl-C now only cuts the printing short
    if result.exception is not None:
        print(f"cosim: error: {result.exception}", file=sys.stderr)
    return result.exit_code


def _print_result(args: argparse.Namespace, result, out: Path) -> None:
    """The per-case lines, verdicts, profiles and comparisons of a finished ``cosim run``."""
    if not args.quiet:
        for name, case in result.cases.items():
            figures = ", ".join(f"{k}={_short(v)}" for k, v in case.metrics.items())
            print(f"{name}: {case.status}" + (f"  {figures}" if figures else ""))
            if case.ended_by is not None:
                print(f"  ended at t={case.stopped_at_s:g} s: {case.ended_by}")
            for verdict in result.audits.get(name, {}).values():
                print(f"  audit {verdict.describe()}")
    for name, case in result.cases.items():
        if case.profile is not None:
            from .master import profile_table

            print(
                f"{name}: {case.wall_time_s:.2f} s wall for {case.sim_time_s:g} s simulated "
                f"(real-time factor {case.sim_time_s / case.wall_time_s:.2f}); per tick:"
            )
            print(profile_table(dict(case.profile)))
    if not args.quiet:
        for name, value in result.comparisons.items():
            print(f"{name} = {_short(value)}")
        print(f"{result.status}: results in {out}")


def _sweep(args: argparse.Namespace) -> int:
    from .sweep import load_sweep, run_sweep

    if args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    sweep = load_sweep(args.study, args.set or [])
    out = Path(args.out) if args.out else Path("results") / f"{Path(args.study).stem}_sweep"
    tty = sys.stderr.isatty() and not args.quiet

    def progress(done: int, total: int, failed: int) -> None:
        if args.quiet:
            return
        text = f"sweep {Path(args.study).name}: {done}/{total} runs finished, {failed} failed"
        print(("\r" if tty else "") + text, end="" if tty else "\n", file=sys.stderr, flush=True)

    where = (
        f"Dask scheduler {args.scheduler}"
        if args.scheduler
        else (f"{args.workers} worker processes" if args.workers > 1 else "this process")
    )
    if not args.quiet:
        print(f"{len(sweep.runs)} runs over {', '.join(sweep.keys)} on {where}", file=sys.stderr)
    result = run_sweep(
        sweep,
        out,
        workers=args.workers,
        scheduler=args.scheduler,
        base_settings=args.set or [],
        retry_failed=args.retry_failed,
        progress=progress,
    )
    if tty:
        print(file=sys.stderr)
    if not args.quiet:
        print(
            f"{result.ran} runs done in {result.wall_time_s:.1f} s, {result.skipped} already finished, "
            f"{result.failed} failed; table {out / 'sweep.csv'}, report {result.report}"
        )
    return 1 if result.failed else 0


def _check(args: argparse.Namespace) -> int:
    from .check import check_study

    report = check_study(args.study, args.set or [])
    for line in report.lines:
        print(line)
    for problem in report.problems:
        print(f"cosim: problem: {problem}", file=sys.stderr)
    print(f"{args.study}: " + ("ok" if report.ok else f"{len(report.problems)} problem(s)"))
    return 0 if report.ok else 2


def _short(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return "[" + ", ".join(_short(v) for v in value) + "]"
    return str(value)


def _audit(args: argparse.Namespace) -> int:
    from .audits import run_audits
    from .recorder import holds_log, load_log
    from .results import AUDIT_FAILED_EXIT

    run_dir = Path(args.run_dir)
    logs = sorted(p for p in run_dir.glob("*/log") if holds_log(p))
    summary = run_dir / "summary.json"
    recorded = json.loads(summary.read_text()).get("cases", {}) if summary.is_file() else {}
    lost = [name for name, case in recorded.items() if case.get("rows") and run_dir / name / "log" not in logs]
    if lost:
        raise InputError(f"{run_dir}: case '{lost[0]}' recorded {recorded[lost[0]]['rows']} rows, but its log is gone")
    if not logs:
        raise InputError(f"{run_dir} holds no case logs (expected <case>/log/part-*.parquet)")
    rows = []
    for folder in logs:
        log = load_log(folder)  # verified against its manifest: a damaged log is refused, naming the part
        case = recorded.get(folder.parent.name, {})
        if not log.complete:
            raise InputError(f"{folder}: the log is incomplete (its run never closed it: killed?); not audited")
        if case.get("rows") is not None and case["rows"] != len(log):
            raise InputError(
                f"{folder}: holds {len(log)} rows, but {summary} says the run recorded {case['rows']}: "
                "the log is damaged; not audited"
            )
        specs = log.metadata.get("audits", {})
        try:
            verdicts = run_audits(log, specs)
        except CosimError as exc:  # name the log it came from
            raise InputError(f"{folder}: {exc}") from None
        rows += [(folder.parent.name, verdict) for verdict in verdicts.values()]
    if not rows:
        print(f"{run_dir}: no audits were declared for these runs")
        return 0
    for case, verdict in rows:
        lo, hi = verdict.window
        print(f"{case}: {verdict.describe()}; window {lo:.4g} .. {hi:.4g} s")
    unexpected = sum(not v.ok for _, v in rows)
    print(f"{len(rows)} audits, " + (f"{unexpected} not as expected" if unexpected else "all as expected"))
    return AUDIT_FAILED_EXIT if unexpected else 0


def _fmu_build(args: argparse.Namespace) -> int:
    from .fmubuild import build_fmu, find_plant

    folder = find_plant(args.plant, [Path.cwd()])  # a folder here, or a plant on the search path
    for version in args.fmi_version:
        print(build_fmu(folder, version, args.out, force=args.force))
    return 0


def _fmu_info(args: argparse.Namespace) -> int:
    from .fmu import FmuBlock, open_fmu
    from .fmu.ports import variable_unit

    file = open_fmu(args.fmu)
    try:
        md = file.model_description
        block = FmuBlock("fmu", file)
        info = {
            "path": str(file.path),
            "sha256": file.sha256,
            "fmi_version": md.fmiVersion,
            "model_name": md.modelName,
            "identifier": file.identifier,
            "interfaces": list(file.interfaces),
            "continuous_states": md.numberOfContinuousStates,
            "event_indicators": md.numberOfEventIndicators,
            "generation_tool": md.generationTool,
            "description": md.description,
            "default_step": getattr(md.defaultExperiment, "stepSize", None),
            "feedthrough": block.feedthrough,
            "feedthrough_rule": block.feedthrough_rule.rule,
            "not_ports": block.ignored,
            "inputs": [_port(p) for p in block.inputs],
            "outputs": [_port(p) for p in block.outputs],
            "parameters": [
                {
                    "name": v.name,
                    "type": v.type,
                    "start": v.start,
                    "unit": variable_unit(v),
                    "structural": v.causality == "structuralParameter",
                    "description": v.description or "",
                }
                for v in md.modelVariables
                if v.causality in ("parameter", "structuralParameter")
            ],
        }
        block.close()
    finally:
        file.close()
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    names = {"co_simulation": "co-simulation", "model_exchange": "model exchange"}
    interfaces = " and ".join(names[i] for i in info["interfaces"])
    print(
        f"{info['model_name']} ({info['path']})\n  FMI {info['fmi_version']} {interfaces}, "
        f"identifier {info['identifier']}, generated by {info['generation_tool']}"
    )
    if "model_exchange" in info["interfaces"]:
        print(
            f"  model exchange: {info['continuous_states']} continuous states, {info['event_indicators']} event "
            'indicators (integrated by CVode in the block: interface = "model_exchange")'
        )
    print(f"  sha256 {info['sha256']}")
    print(f"  direct feedthrough: {'yes' if info['feedthrough'] else 'no'} ({info['feedthrough_rule']})")
    for kind in ("inputs", "outputs"):
        print(f"  {kind}:")
        for p in info[kind]:
            kind = "" if p["kind"] == "Float64" else f" {p['kind']}"
            print(f"    {p['name']:<16} size {p['size']:<3} [{p['unit']}]{kind}  {p['description']}")
    if info["not_ports"]:
        print("  inputs/outputs not exposed as ports (strings, binaries, clocks): " + ", ".join(info["not_ports"]))
    print("  parameters:")
    for p in info["parameters"]:
        structural = " (structural parameter: not settable from a study)" if p["structural"] else ""
        print(f"    {p['name']:<16} = {p['start']:<10} [{p['unit']}]{structural}  {p['description']}")
    return 0


def _port(port) -> dict:
    return {"name": port.name, "size": port.size, "unit": port.unit, "kind": port.kind, "description": port.description}


def _fmu_validate(args: argparse.Namespace) -> int:
    from fmpy.validation import validate_fmu

    from .fmu import open_fmu

    open_fmu(args.fmu).close()
    problems = validate_fmu(str(args.fmu))
    if problems:
        print(f"{args.fmu}: {len(problems)} problem(s):")
        for problem in problems:
            print(f"  {problem}")
        return 2
    print(f"{args.fmu}: valid")
    return 0


def _export_fmu(args: argparse.Namespace) -> int:
    from .fmu_export import export_block

    print(export_block(args.study, args.block, args.out, args.case, args.set or []))
    return 0


def _export_ssp(args: argparse.Namespace) -> int:
    from .ssp import export_ssp

    print(export_ssp(args.study, args.out, args.case, args.set or []))
    return 0


def _completion(args: argparse.Namespace) -> int:
    import shtab

    print(shtab.complete(parser(_tools()), shell=args.shell))
    return 0


def _export(args: argparse.Namespace) -> int:
    from .export import export_run

    for path in export_run(args.run, args.format, args.out, args.case):
        print(path)
    return 0


def _blocks(args: argparse.Namespace) -> int:
    from . import catalog

    if args.name is not None:
        block = catalog.describe(args.name)
        print(json.dumps(block.as_dict(), indent=1) if args.json else catalog.text(block))
        return 0
    names = catalog.every_type()
    if args.json:
        print(json.dumps(names))
        return 0
    from .registry import resolve

    width = max(len(n) for n in names)
    for name in names:
        doc = (resolve(name).__doc__ or "").strip().split("\n")[0]
        print(f"{name:{width}}  {doc}")
    print("\ncosim blocks NAME: a type's parameters (with defaults) and ports")
    return 0


TOOLS_GROUP = "adaptive_cosim.tools"


def _tools() -> dict:
    """The subcommands other packages register (``adaptive_cosim.tools``: ``cosim tune-pd`` ...), unloaded."""
    from importlib.metadata import entry_points

    return {ep.name: ep for ep in entry_points(group=TOOLS_GROUP)}


def _tool_summary(entry) -> str:
    """The first line of a tool module's docstring, read from its source: neither the tool nor its
    packages are imported (``cosim --help`` stays light)."""
    import ast
    from importlib.util import find_spec

    top, *inner = entry.module.split(".")
    try:
        spec = find_spec(top)  # a top-level name: found, not imported
        if spec is None or not spec.submodule_search_locations:
            return ""
        base = Path(next(iter(spec.submodule_search_locations))).joinpath(*inner)
        source = base.with_suffix(".py") if base.with_suffix(".py").is_file() else base / "__init__.py"
        return (ast.get_docstring(ast.parse(source.read_text(encoding="utf-8"))) or "").strip().split("\n")[0]
    except (ImportError, OSError, SyntaxError, ValueError):
        return ""


def _run_tool(name: str, entry, argv: list[str]) -> int:
    """A registered tool, as ``cosim NAME ARGS``: its own parser, told its name."""
    import inspect

    tool = entry.load()
    takes_prog = "prog" in inspect.signature(tool).parameters
    tool(argv, prog=f"cosim {name}") if takes_prog else tool(argv)
    return 0


def _version() -> str:
    """The installed package's version, with Python's and FMPy's (what a bug report needs)."""
    import platform
    from importlib import metadata

    def version(name: str) -> str:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return "not installed"

    return f"{version('adaptive-cosim')} (Python {platform.python_version()}, FMPy {version('fmpy')})"


def _file(action: argparse.Action) -> None:
    """Mark an argument as a file name, for the completion scripts (``cosim completion``)."""
    action.complete = {"bash": "_shtab_compgen_files", "zsh": "_files", "tcsh": "f"}


class _VersionAction(argparse.Action):
    """``--version``, its text found only when asked (the packages' metadata costs a run's start-up)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"{parser.prog} {_version()}")  # on stdout, as argparse's own version action prints
        parser.exit()


def parser(tools: dict | None = None) -> argparse.ArgumentParser:
    """The argument parser of ``cosim``; ``tools`` (:func:`_tools`) lists the registered tools too.

    A built-in command is parsed without them: finding the tools and reading
    their summaries from source is most of the parser's cost.
    """
    p = argparse.ArgumentParser(prog="cosim", description="Co-simulation of FMU plants with Python controllers.")
    p.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    p.add_argument("--version", action=_VersionAction, help="show the version (with Python's and FMPy's) and exit")
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a study file")
    _file(run.add_argument("study", help="the study's TOML file, or an SSP archive (.ssp) of FMUs"))
    run.add_argument("--out", help="result folder (default results/<study name>, or -2, -3... if that one is used)")
    run.add_argument(
        "--case",
        action="append",
        metavar="CASE",
        help="run only this case (repeatable; into a folder with the others: merged into its summary)",
    )
    run.add_argument(
        "--force", action="store_true", help="move the folder's earlier results aside (to NAME.old) and run afresh"
    )
    run.add_argument(
        "--ignore-disk-space", action="store_true", help="run even if the logs' estimated size exceeds the free space"
    )
    run.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a setting, e.g. plant.parameters.m=2.0 (repeatable)",
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar, no summary lines")
    run.add_argument(
        "--profile",
        action="store_true",
        help="time every block method and the recorder, per tick (adds ~0.1 us per call)",
    )
    run.add_argument(
        "--check-contract",
        action="store_true",
        help="hold every block to the block contract at every firing: output called twice, its state "
        "compared (several times slower; for developing blocks)",
    )
    run.add_argument(
        "--no-fuse",
        action="store_true",
        help="call every block from Python, not the fused C loop (the same results bit for bit; slower)",
    )
    run.set_defaults(func=_run)
    for name, entry in sorted((tools or {}).items()):  # listed here; run by main() with their own parsers
        sub.add_parser(name, help=_tool_summary(entry).rstrip(".") + f" (cosim {name} --help)", add_help=False)
    export = sub.add_parser(
        "export", help="a run's logs as CSV, MAT (Dymola's format) or Parquet: time first, FMI names, units"
    )
    export.add_argument("run", help="a result folder (cosim run's)")
    export.add_argument("--format", required=True, choices=["csv", "mat", "parquet"], help="the file format")
    export.add_argument("--case", action="append", metavar="CASE", help="only this case's log (repeatable)")
    export.add_argument("--out", help="the folder to write into (default RUN/export)")
    export.set_defaults(func=_export)
    export_fmu = sub.add_parser(
        "export-fmu", help="a study's block as an FMI 2.0 co-simulation FMU (pythonfmu), for other masters"
    )
    _file(export_fmu.add_argument("study", help="the study's TOML file"))
    export_fmu.add_argument("block", help="the block's name in the study")
    export_fmu.add_argument("out", help="the .fmu file to write")
    export_fmu.add_argument("--case", help="the block as this case has it (default: the first case)")
    export_fmu.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a setting first")
    export_fmu.set_defaults(func=_export_fmu)
    export_ssp = sub.add_parser(
        "export-ssp", help="a study as an SSP 1.0 archive: its plant and blocks as FMUs, wires, parameters"
    )
    _file(export_ssp.add_argument("study", help="the study's TOML file"))
    export_ssp.add_argument("out", help="the .ssp file to write")
    export_ssp.add_argument("--case", help="the case to export (default: the first)")
    export_ssp.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a setting first")
    export_ssp.set_defaults(func=_export_ssp)
    completion = sub.add_parser(
        "completion", help='a shell completion script: eval "$(cosim completion bash)" (or zsh, tcsh)'
    )
    completion.add_argument("shell", choices=["bash", "zsh", "tcsh"])
    completion.set_defaults(func=_completion)
    blocks = sub.add_parser(
        "blocks", help="the block types a study can name: all of them, or one with its parameters and ports"
    )
    blocks.add_argument("name", nargs="?", help="a type name (or module:Class): its parameters, defaults and ports")
    blocks.add_argument("--json", action="store_true", help="print JSON")
    blocks.set_defaults(func=_blocks)
    check = sub.add_parser("check", help="verify a study's wiring and FMU interfaces without running it")
    _file(check.add_argument("study", help="the study's TOML file"))
    check.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a setting")
    check.set_defaults(func=_check)
    sweep = sub.add_parser("sweep", help="run a study's [sweep]: every run in its own folder, a table and a report")
    sweep.add_argument("study", help="the study's TOML file, with a [sweep] table")
    sweep.add_argument("--out", help="result folder (default results/<study>_sweep)")
    sweep.add_argument("--workers", type=int, default=1, help="local worker processes (default 1: this process)")
    sweep.add_argument("--scheduler", help="address of a Dask distributed scheduler to run on instead")
    sweep.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a setting of every run")
    sweep.add_argument("--retry-failed", action="store_true", help="re-run runs that failed before")
    sweep.add_argument("--quiet", action="store_true", help="no progress, no summary line")
    sweep.set_defaults(func=_sweep)
    audit = sub.add_parser("audit", help="recompute a run's energy and passivity audits from its logs")
    audit.add_argument("run_dir", help="a result folder written by cosim run")
    audit.set_defaults(func=_audit)
    fmu = sub.add_parser("fmu", help="build, inspect or validate FMUs")
    fmu = fmu.add_subparsers(dest="fmu_command", required=True)
    build = fmu.add_parser("build", help="build a plant FMU from its sources")
    build.add_argument("plant", help="a plant name under fmus/ or a plant folder")
    build.add_argument("--out", help="copy the FMU into this folder (NAME.fmu for FMI 3.0, NAME_fmi2.fmu for 2.0)")
    build.add_argument(
        "--fmi-version", type=int, choices=(2, 3), action="append", help="FMI version (repeatable; default 3)"
    )
    build.add_argument("--force", action="store_true", help="rebuild even if cached")
    build.set_defaults(func=_fmu_build)
    info = fmu.add_parser("info", help="describe an FMU's ports and parameters")
    info.add_argument("fmu")
    info.add_argument("--json", action="store_true")
    info.set_defaults(func=_fmu_info)
    validate = fmu.add_parser("validate", help="check an FMU with FMPy's validator")
    validate.add_argument("fmu")
    validate.set_defaults(func=_fmu_validate)
    return p


def _deliver_interrupts_from_finalizers() -> None:
    """A Ctrl-C that lands while Python runs a finalizer (a weakref callback, a ``__del__``) is
    "ignored" by CPython: a traceback on stderr, and the interrupt lost. It is delivered again
    instead, so the program stops where it would have (the run's summary says interrupted)."""
    import _thread

    default = sys.unraisablehook

    def hook(unraisable) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            # From another thread, started without waiting for it: raised in the hook itself, it
            # would be dropped again. That thread runs once this one lets go of the interpreter,
            # after the hook has returned.
            _thread.start_new_thread(_thread.interrupt_main, ())
            return
        default(unraisable)

    sys.unraisablehook = hook


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``cosim`` console script.

    As the process's own command (``argv`` None), a Ctrl-C after the outcome is
    decided is ignored: everything is written, and in the last moments of the
    process it would only turn the exit status into a death by SIGINT (-2).
    """
    try:
        return _main(argv)
    finally:
        if argv is None:
            signal.signal(signal.SIGINT, signal.SIG_IGN)


def _main(argv: list[str] | None) -> int:
    _deliver_interrupts_from_finalizers()
    argv = sys.argv[1:] if argv is None else list(argv)
    builtin = parser()
    if argv and argv[0] in _commands(builtin):
        return _parsed(builtin, argv)
    tools = _tools()
    if argv and argv[0] in tools:
        logging.basicConfig(level=logging.WARNING, format="cosim: %(levelname)s: %(message)s")
        try:
            return _run_tool(argv[0], tools[argv[0]], argv[1:])
        except CosimError as exc:
            print(f"cosim: error: {exc}", file=sys.stderr)
            return 2 if isinstance(exc, InputError) else exc.exit_code
        except KeyboardInterrupt:
            print("cosim: interrupted", file=sys.stderr)
            return 1
    return _parsed(parser(tools), argv)


def _commands(p: argparse.ArgumentParser) -> set[str]:
    """The subcommands a parser knows."""
    return {name for action in p._subparsers._group_actions for name in action.choices}


def _parsed(p: argparse.ArgumentParser, argv: list[str]) -> int:
    """Parse ``argv`` and run its command: exit status 2 for bad input, 1 for a Ctrl-C."""
    args = p.parse_args(argv)
    if getattr(args, "fmi_version", 0) is None:
        args.fmi_version = [3]
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING, format="cosim: %(levelname)s: %(message)s"
    )
    try:
        return args.func(args)
    except InputError as exc:
        print(f"cosim: error: {exc}", file=sys.stderr)
        return 2
    except CosimError as exc:
        print(f"cosim: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        hint = " (a sweep resumes where it stopped when run again)" if args.command == "sweep" else ""
        print(f"cosim: interrupted{hint}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # the reader went away (cosim fmu info X | head): stop quietly, as cat does
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # Python's own flush at exit must not fail
        return 141  # 128 + SIGPIPE, what a shell reports for a process killed by a closed pipe


if __name__ == "__main__":
    sys.exit(main())
