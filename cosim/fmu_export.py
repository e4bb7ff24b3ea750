"""A study's block exported as an FMI 2.0 co-simulation FMU (through pythonfmu), to run in other masters.

``cosim export-fmu STUDY BLOCK OUT.fmu`` packs the block's type and its
parameters as the study gives them into a pythonfmu slave: each input and
output element is an FMI variable (``q[1]``... for a port ``q`` of 4), and
the FMU's step is the block's firing interval. An output is computed when a
master reads it, from the inputs it set last (the block's ``output``), and
``doStep`` commits the block's ``update``: a master that sets the inputs,
reads the outputs and then steps (as :class:`~cosim.fmu.FmuBlock` does with
a feedthrough FMU) gets the in-process block's values, with no step of delay.

The FMU runs the project's Python code: it needs a Python with this package
installed (the one that loads it, in FMPy, libcosim or this master), and the
robot files it names are absolute paths on this machine.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from .errors import InputError

SLAVE = '''"""The block {name!r} of {study!r}, exported by adaptive-cosim (cosim export-fmu)."""

import json
import zlib

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

from cosim.block import RunContext
from cosim.fused import detached_signals
from cosim.registry import resolve

SPEC = json.loads({spec!r})


class {cls}(Fmi2Slave):
    author = "adaptive-cosim"
    description = SPEC["description"]

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.block = resolve(SPEC["type"])(SPEC["name"], **SPEC["parameters"])
        self.u, self.y = detached_signals(self.block)
        self.time, self.fresh = SPEC["t0"], False
        for port in self.block.inputs:
            for i, name in enumerate(_names(port)):
                start = float(np.resize(np.ravel(port.initial), port.size)[i])
                self.register_variable(Real(name, causality=Fmi2Causality.input, start=start,
                                            variability=Fmi2Variability.continuous,
                                            getter=self._reader(self.u, port.name, i),
                                            setter=self._writer(port.name, i)))
        for port in self.block.outputs:
            for i, name in enumerate(_names(port)):
                self.register_variable(Real(name, causality=Fmi2Causality.output,
                                            variability=Fmi2Variability.continuous, getter=self._output(port.name, i)))

    def _reader(self, signals, port, i):
        return lambda: float(signals[port][i])

    def _writer(self, port, i):
        def write(value):
            self.u[port][i] = value
            self.fresh = False  # the outputs are computed again from the inputs as set now
        return write

    def _output(self, port, i):
        def read():
            if not self.fresh:
                self.block.output(self.time, self.u, self.y)
                self.fresh = True
            return float(self.y[port][i])
        return read

    def exit_initialization_mode(self):
        rng = np.random.default_rng([SPEC["seed"], zlib.crc32(SPEC["name"].encode())])  # as cosim.master seeds it
        self.block.reset(RunContext(SPEC["t0"], SPEC["h"], SPEC["dt"], rng, None))
        self.time, self.fresh, self.ticks = SPEC["t0"], False, 0

    def do_step(self, current_time, step_size):
        if not self.fresh:
            self.block.output(current_time, self.u, self.y)
        self.block.update(current_time, self.u)
        # The next output's time as cosim's master computes it, t0 + k h with k a whole number of ticks
        # (not t + dt, which can differ in the last bit): where the steps are the block's own.
        ticks = self.ticks + round(step_size / SPEC["h"])
        on_grid = SPEC["t0"] + ticks * SPEC["h"]
        if abs(on_grid - (current_time + step_size)) <= 1e-9 * max(1.0, abs(on_grid)):
            self.time, self.ticks = on_grid, ticks
        else:
            self.time = current_time + step_size
        self.fresh = False
        return True

    def terminate(self):
        self.block.finish()


def _names(port):
    return [port.name] if port.size == 1 else [f"{{port.name}}[{{i + 1}}]" for i in range(port.size)]
'''


def export_block(
    study_path: Path | str,
    block: str,
    out: Path | str,
    case: str | None = None,
    settings: tuple[str, ...] | list[str] = (),
) -> Path:
    """Write the block ``block`` of a study (as case ``case`` has it) as an FMI 2.0 co-simulation FMU.

    Raises
    ------
    InputError
        For a block the study does not have, the plant (already an FMU), or pythonfmu missing.
    """
    try:
        from pythonfmu import FmuBuilder
    except ImportError:
        raise InputError("cosim export-fmu needs pythonfmu: pip install pythonfmu") from None
    from . import registry
    from .runner import FmuFiles, block_parameters
    from .study import load_study

    study = load_study(study_path, settings)
    config = study.case(case) if case is not None else study.cases[0]
    specs = {spec.name: spec for spec in config.blocks}
    if block not in specs:
        raise InputError(f"{study.path}: no block {block!r}; the blocks: {', '.join(specs)}")
    spec = specs[block]
    cls = registry.resolve(spec.type, study.folders)
    from .fmu import FmuBlock

    if issubclass(cls, FmuBlock):
        raise InputError(f"{study.path}: {block} is an FMU already")
    parameters = block_parameters(cls, spec, FmuFiles(study))
    meta = {
        "name": block,
        "type": f"{cls.__module__}:{cls.__qualname__}",
        "parameters": parameters,
        "description": f"{block} ({spec.type}) of {study.name}, case {config.name}",
        "t0": config.start_time,
        "h": config.step,
        "dt": config.step * spec.period,
        "seed": config.seed,
    }
    identifier = "".join(c if c.isalnum() else "_" for c in Path(out).stem) or "block"
    if identifier[0].isdigit():
        identifier = "fmu_" + identifier
    with tempfile.TemporaryDirectory() as folder:
        script = Path(folder) / f"{identifier}.py"
        spec_text = json.dumps(meta)
        script.write_text(SLAVE.format(name=block, study=study.name, spec=spec_text, cls=identifier))
        built = FmuBuilder.build_FMU(script, dest=Path(folder))
        target = Path(out)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(Path(built).read_bytes())
    return target
