"""SSP 1.0 (the Modelica Association's System Structure and Parameterization): a study out, a system in.

``cosim export-ssp STUDY OUT.ssp`` writes one ``.ssp`` archive:
``SystemStructure.ssd`` and, under ``resources/``, the plant's FMI 2.0 FMU
and every Python block as an FMI 2.0 FMU (:mod:`cosim.fmu_export`, its
parameters inside it). Each component lists its FMU's inputs and outputs as
connectors (with their units), each wire of the study is one connection per
element, and the plant's parameters are a parameter set bound to it. SSP has
no rates: the master step, each component's period and offset and the
log's decimation travel in an annotation of this project's
(``org.adaptive-cosim.rates``), which other tools skip.

``cosim run SYSTEM.ssp`` runs an SSP of FMUs on this master: the archive is
unpacked, each component becomes an FMU block (the one named ``plant`` the
study's plant), the connections that join whole ports element by element
become wires, the parameter sets the FMUs' parameters, the default
experiment the duration, the annotation (if any) the step and rates; a
system without it needs ``--set study.step=...``.
"""

from __future__ import annotations

import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import replace
from pathlib import Path

from .errors import InputError, StudyError

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
RATES = "org.adaptive-cosim.rates"

for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _ports(fmu: Path) -> tuple[list, list, dict]:
    """An FMU's input and output ports with their variables (as FmuBlock groups them), and its variables."""
    from fmpy import read_model_description

    from .fmu.ports import group_ports

    md = read_model_description(str(fmu))
    if md.fmiVersion != "2.0":
        raise InputError(f"{fmu}: SSP 1.0 connects FMI 2.0 FMUs; this one is FMI {md.fmiVersion}")
    return (
        group_ports(md.modelVariables, "input"),
        group_ports(md.modelVariables, "output"),
        {v.name: v for v in md.modelVariables},
    )


def _connectors(component: ET.Element, ports: tuple, kind: str) -> None:
    for members in ports[1]:
        for var in members:
            connector = ET.SubElement(component, _q("ssd", "Connector"), name=var.name, kind=kind)
            unit = getattr(var, "unit", None) or (var.declaredType.unit if getattr(var, "declaredType", None) else None)
            ET.SubElement(connector, _q("ssc", "Real"), **({"unit": unit} if unit else {}))


def _members(ports: tuple) -> dict[str, list[str]]:
    return {port.name: [v.name for v in members] for port, members in zip(*ports, strict=True)}


def _parameter_values(values: dict, variables: dict, where: str) -> list[tuple[str, float]]:
    """``name = value`` pairs for an FMU's variables: an array's values to its elements ``name[1]``..."""
    out = []
    for name, value in values.items():
        items = value if isinstance(value, list | tuple) else [value]
        if isinstance(value, list | tuple) and f"{name}[1]" in variables:
            out += [(f"{name}[{i + 1}]", float(v)) for i, v in enumerate(items)]
        elif name in variables and not isinstance(value, list | tuple):
            out.append((name, float(value)))
        else:
            raise InputError(f"{where}: parameter {name!r} = {value!r} has no FMU variable to go to")
    return out


def _evaluation_order(study, config, fmus) -> dict[str, int]:
    """Each block's place in the case's evaluation order (the diagram built, then closed)."""
    from .runner import build_case

    blocks, built = build_case(study, config, fmus)
    try:
        return {block.name: i for i, block in enumerate(built.blocks)}
    finally:
        for block in blocks:
            block.close()


def export_ssp(
    study_path: Path | str, out: Path | str, case: str | None = None, settings: tuple[str, ...] | list[str] = ()
) -> Path:
    """Write a study's case (default: its first) as an SSP 1.0 archive.

    The connections are listed in the case's evaluation order (by the block
    each starts from): a master that reads and writes them in that order
    before stepping, as FMPy's ``simulate_ssp`` does, sees each feedthrough
    block's output from the inputs of the same step, as this master does.

    Raises
    ------
    InputError
        For a plant that is not FMI 2.0 or a block pythonfmu cannot export.
    """
    from .fmu_export import export_block
    from .registry import resolve
    from .runner import FmuFiles
    from .study import load_study

    study = load_study(study_path, settings)
    config = study.case(case) if case is not None else study.cases[0]
    fmus = FmuFiles(study)
    order = _evaluation_order(study, config, fmus)
    root = ET.Element(_q("ssd", "SystemStructureDescription"), version="1.0", name=study.name,
                      generationTool="adaptive-cosim")  # fmt: skip
    system = ET.SubElement(root, _q("ssd", "System"), name=study.name, description=study.description[:200])
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    members: dict[str, tuple[dict, dict]] = {}
    rates = ET.Element("Rates", step=repr(config.step), decimation=str(config.record.decimation))
    with tempfile.TemporaryDirectory() as folder:
        resources = Path(folder) / "resources"
        resources.mkdir()
        for spec in config.blocks:
            from .fmu import FmuBlock

            file = resources / f"{spec.name}.fmu"
            is_fmu = issubclass(resolve(spec.type, study.folders), FmuBlock)
            if is_fmu:
                source = fmus.path_for(replace(spec, fmi_version=2), "plant" if spec.name == "plant" else spec.name)
                shutil.copyfile(source, file)
            else:
                export_block(study.path, spec.name, file, config.name, settings)
            inputs, outputs, variables = _ports(file)
            members[spec.name] = (_members(inputs), _members(outputs))
            kind = "application/x-fmu-sharedlibrary"
            component = ET.SubElement(elements, _q("ssd", "Component"), name=spec.name, type=kind,
                                      source=f"resources/{file.name}")  # fmt: skip
            connectors = ET.SubElement(component, _q("ssd", "Connectors"))
            _connectors(connectors, inputs, "input")
            _connectors(connectors, outputs, "output")
            if is_fmu and spec.parameters:
                values = _parameter_values(dict(spec.parameters), variables, f"{study.path}: {spec.name}.parameters")
                bindings = ET.SubElement(component, _q("ssd", "ParameterBindings"))
                binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
                holder = ET.SubElement(binding, _q("ssd", "ParameterValues"))
                parameter_set = ET.SubElement(holder, _q("ssv", "ParameterSet"), version="1.0", name=spec.name)
                parameters = ET.SubElement(parameter_set, _q("ssv", "Parameters"))
                for name, value in values:
                    parameter = ET.SubElement(parameters, _q("ssv", "Parameter"), name=name)
                    ET.SubElement(parameter, _q("ssv", "Real"), value=repr(value))
            ET.SubElement(rates, "Component", name=spec.name, period=str(spec.period), offset=str(spec.offset))
        connections = ET.SubElement(system, _q("ssd", "Connections"))
        by_source = sorted(config.wires.items(), key=lambda wire: order.get(wire[1].split(".")[0], len(order)))
        for target, source in by_source:
            (dst, dst_port), (src, src_port) = target.split(".", 1), source.split(".", 1)
            if src not in members or dst not in members:
                continue  # the audits' monitor is this master's, not the system's
            starts, ends = members[src][1][src_port], members[dst][0][dst_port]
            for start, end in zip(starts, ends, strict=True):
                ET.SubElement(connections, _q("ssd", "Connection"), startElement=src, startConnector=start,
                              endElement=dst, endConnector=end)  # fmt: skip
        ET.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=repr(config.start_time),
                      stopTime=repr(config.start_time + config.duration))  # fmt: skip
        annotations = ET.SubElement(root, _q("ssd", "Annotations"))
        annotation = ET.SubElement(annotations, _q("ssc", "Annotation"), type=RATES)
        annotation.append(rates)
        ET.ElementTree(root).write(Path(folder) / "SystemStructure.ssd", encoding="UTF-8", xml_declaration=True)
        target = Path(out)
        target.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.write(Path(folder) / "SystemStructure.ssd", "SystemStructure.ssd")
            for file in sorted(resources.iterdir()):
                archive.write(file, f"resources/{file.name}")
    return target


def _unpacked(path: Path) -> Path:
    """The archive unpacked once per content, under the user cache."""
    from .cache import cache_root, sha256_file

    folder = cache_root() / "ssp" / sha256_file(path)[:16]
    if not (folder / "SystemStructure.ssd").is_file():
        partial = folder.with_name(folder.name + ".partial")
        shutil.rmtree(partial, ignore_errors=True)
        try:
            with zipfile.ZipFile(path) as archive:
                archive.extractall(partial)
        except zipfile.BadZipFile as exc:
            raise InputError(f"{path}: not an SSP archive: {exc}") from None
        if not (partial / "SystemStructure.ssd").is_file():
            raise InputError(f"{path}: no SystemStructure.ssd in the archive")
        shutil.rmtree(folder, ignore_errors=True)
        partial.rename(folder)
    return folder


def _port_of(connector: str) -> tuple[str, int]:
    """A connector's port and its 1-based element (a scalar port's one element is 1)."""
    from .export import element_of

    port, index = element_of(connector)
    return port, 1 if index is None else index


def study_tables(ssd: Path) -> dict:
    """A study's tables (as a study file has them) for an SSP's system description.

    Raises
    ------
    StudyError
        Naming the file, for a structure this master cannot run (nested systems, a connection of
        some elements of a port only, a component that is not an FMU).
    """
    try:
        root = ET.parse(ssd).getroot()
    except ET.ParseError as exc:
        raise StudyError(f"{ssd}: not XML: {exc}") from None
    system = root.find("ssd:System", NS)
    if system is None:
        raise StudyError(f"{ssd}: no ssd:System")
    if system.find("ssd:Elements/ssd:System", NS) is not None:
        raise StudyError(f"{ssd}: nested systems are not supported: flatten the system first")
    rates = root.find(f"ssd:Annotations/ssc:Annotation[@type='{RATES}']/Rates", NS)
    periods = {} if rates is None else {c.get("name"): c for c in rates.findall("Component")}
    tables: dict = {"study": {"name": system.get("name") or root.get("name") or ssd.parent.name}, "blocks": {}}
    if system.get("description"):
        tables["study"]["description"] = system.get("description")
    if rates is not None:
        tables["study"]["step"] = float(rates.get("step"))
        tables["record"] = {"decimation": int(rates.get("decimation", 1))}
    experiment = root.find("ssd:DefaultExperiment", NS)
    if experiment is not None and experiment.get("stopTime") is not None:
        start = float(experiment.get("startTime", 0.0))
        tables["study"]["duration"] = float(experiment.get("stopTime")) - start
        if start:
            tables["study"]["start_time"] = start
    for component in system.findall("ssd:Elements/ssd:Component", NS):
        name, source = component.get("name"), component.get("source")
        kind = component.get("type", "application/x-fmu-sharedlibrary")
        if kind != "application/x-fmu-sharedlibrary" or not source:
            raise StudyError(f"{ssd}: component {name!r} is not an FMU ({kind})")
        table: dict = {"fmu": source, "fmi_version": 2}
        values = {p.get("name"): float(r.get("value"))
                  for p in component.findall("ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/"
                                             "ssv:ParameterSet/ssv:Parameters/ssv:Parameter", NS)
                  if (r := p.find("ssv:Real", NS)) is not None}  # fmt: skip
        if values:
            table["parameters"] = values
        if name in periods:
            table["period"] = int(periods[name].get("period", 1))
            table["offset"] = int(periods[name].get("offset", 0))
        if name == "plant":
            table.pop("period", None), table.pop("offset", None)
            tables["plant"] = table
        else:
            tables["blocks"][name] = {"type": "FMU", **table}
    wires: dict[tuple[str, str, str, str], list[tuple[int, int]]] = {}
    for c in system.findall("ssd:Connections/ssd:Connection", NS):
        (src_port, i), (dst_port, j) = _port_of(c.get("startConnector")), _port_of(c.get("endConnector"))
        key = (c.get("startElement"), src_port, c.get("endElement"), dst_port)
        wires.setdefault(key, []).append((i, j))
    tables["wires"] = {}
    for (src, src_port, dst, dst_port), pairs in wires.items():
        if sorted(pairs) != [(k, k) for k in range(1, len(pairs) + 1)]:
            raise StudyError(
                f"{ssd}: {src}.{src_port} -> {dst}.{dst_port}: connects elements {sorted(pairs)}, not the whole "
                "port element by element (this master wires whole ports)"
            )
        tables["wires"][f"{dst}.{dst_port}"] = f"{src}.{src_port}"
    return tables


def load_ssp(path: Path | str, settings: tuple[str, ...] | list[str] = ()):
    """An SSP archive as a study of FMU blocks (:func:`study_tables`), unpacked under the user cache.

    Raises
    ------
    InputError, StudyError
        For a file that is not an SSP archive, or a system this master cannot run.
    """
    from .study import study_from_dict

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such SSP file")
    folder = _unpacked(path)
    tables = study_tables(folder / "SystemStructure.ssd")
    return study_from_dict(tables, folder=folder, name=f"{path.name}.toml", settings=settings)
