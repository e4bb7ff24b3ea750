"""``cosim check STUDY``: a study's interface to its FMUs, verified before anything runs.

For every case it opens each FMU (the binary for this platform must be in
it), builds every block, applies the study's port maps (each mapped variable
must exist; its unit must convert to the study's; a mapped FMU input must be
wired as an input and be able to change every step, a mapped output read as
an output), and wires the diagram (every input connected once, sizes and
units equal on every wire). Problems are
collected case by case and named, each with the study key it comes from;
nothing is simulated and no result folder is written.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .errors import CosimError
from .monitors import AuditMonitor


@dataclass
class CheckReport:
    """What :func:`check_study` found."""

    study: Path
    problems: list[str] = field(default_factory=list)
    lines: list[str] = field(default_factory=list)  # what was checked, for the user

    @property
    def ok(self) -> bool:
        """No problem found."""
        return not self.problems


def _fmu_lines(block) -> list[str]:
    """The FMU's ports as the study sees them, with any mapping."""
    from .fmu import FmuBlock

    if not isinstance(block, FmuBlock):
        return []
    md = block.file.model_description
    lines = [
        f"  {block.name}: {block.file.path.name} (FMI {block.file.fmi_version}, {md.modelName}), "
        f"{len(block.inputs)} input and {len(block.outputs)} output ports"
    ]
    variables = {v.name: v for v in md.modelVariables}
    for port in (*block.inputs, *block.outputs):
        mapping = block.port_maps.get(port.name)
        if mapping is None:
            continue
        fmu_var = variables.get(mapping.variable) or variables.get(f"{mapping.variable}[1]")
        causality = getattr(fmu_var, "causality", "?")
        variability = getattr(fmu_var, "variability", "?")
        lines.append(
            f"    {port.name} [{port.unit}] = {mapping.scale:g} x FMU '{mapping.variable}'"
            + (f" + {mapping.offset:g}" if mapping.offset else "")
            + f" ({causality}, {variability})"
        )
    return lines


def _mapping_problems(case, blocks) -> list[str]:
    """Port maps used against their FMU variable's causality, or onto inputs that cannot change per step."""
    from .fmu import FmuBlock

    problems = []
    for block in blocks:
        if not isinstance(block, FmuBlock) or not block.port_maps:
            continue
        variables = {v.name: v for v in block.file.model_description.modelVariables}
        inputs = {p.name for p in block.inputs}
        for name, mapping in block.port_maps.items():
            var = variables.get(mapping.variable) or variables.get(f"{mapping.variable}[1]")
            endpoint = f"{block.name}.{name}"
            as_input = endpoint in case.wires
            as_output = endpoint in case.wires.values()
            if name in inputs and as_output:
                problems.append(
                    f"{block.name}.ports.{name}: maps FMU input '{mapping.variable}', but the study "
                    f"reads {endpoint} as an output"
                )
            if name not in inputs and as_input:
                problems.append(
                    f"{block.name}.ports.{name}: maps FMU {var.causality} '{mapping.variable}', but "
                    f"the study wires {endpoint} as an input"
                )
            if name in inputs and var.variability not in ("continuous", "discrete"):
                problems.append(
                    f"{block.name}.ports.{name}: FMU input '{mapping.variable}' has variability "
                    f"'{var.variability}': it cannot take a new value every step"
                )
    return problems


def _case_mapping_problems(study, case, fmus) -> list[str]:
    from .fmu import FmuBlock
    from .runner import make_block

    blocks = []
    try:
        for spec in case.blocks:
            if spec.ports:
                try:
                    block = make_block(spec, fmus)
                except CosimError:
                    continue  # named when the case is built
                if isinstance(block, FmuBlock):
                    blocks.append(block)
        return _mapping_problems(case, blocks)
    finally:
        for block in blocks:
            block.close()


def check_study(path: Path | str, settings: list[str] | None = None) -> CheckReport:
    """Check every case of a study against its FMUs; never raises for a problem it can name."""
    from .runner import FmuFiles, build_case
    from .study import load_study

    report = CheckReport(Path(path))
    try:
        study = load_study(path, settings or [])
    except CosimError as exc:
        report.problems.append(str(exc))
        return report
    fmus = FmuFiles(study)
    try:
        for case in study.cases:
            mapped = _case_mapping_problems(study, case, fmus)
            report.problems += [f"case {case.name}: {p}" for p in mapped]
            try:
                blocks, built = build_case(study, case, fmus)
            except CosimError as exc:
                if not mapped:  # a map used the wrong way round also breaks the wiring: said above
                    report.problems.append(f"case {case.name}: {exc}")
                continue
            try:
                wires = len(case.wires)
                monitored = [b for b in blocks if isinstance(b, AuditMonitor)]
                own = len(blocks) - len(monitored)
                also = f" (and the monitor of {len(monitored[0].monitors)} audit(s))" if monitored else ""
                report.lines.append(f"case {case.name}: {own} blocks, {wires} wires{also}: ok")
                for source, dest, unit_from, unit_to, scale, shift in built.conversions:
                    report.lines.append(
                        f"  note: wire {source} -> {dest} converts '{unit_from}' to '{unit_to}' "
                        f"(x {scale:.6g}" + (f" {shift:+.6g})" if shift else ")")
                    )
                if case is study.cases[0]:
                    for block in blocks:
                        report.lines += _fmu_lines(block)
            finally:
                for block in blocks:
                    block.close()
    finally:
        fmus.close()
    return report
