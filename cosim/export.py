"""A run's logs in the formats other FMI tools read: CSV, MAT (Dymola's result format) and one Parquet file.

Every export has the conventions those tools share: a ``time`` column first,
then one column per scalar named as FMI names array elements, 1-based
(``plant.q[1]`` for the log's ``plant.q[0]``), and each column's unit:

- CSV: in the header, ``plant.q[1] [rad]`` (a unitless column is its name
  alone); values with 17 significant digits, so they read back exactly;
- MAT: Dymola's trajectory format 1.1, ``binNormal`` (``Aclass``, ``name`` and
  ``description`` a row per variable, ``dataInfo``, ``data_2`` a row per time;
  MATLAB 4, as Dymola and OpenModelica write it), the unit in each
  ``description`` as ``[rad]``;
- Parquet: the unit in each field's metadata (``unit``), as in the log itself,
  and all of them in the file's metadata (``units``, JSON), where readers
  that drop field metadata look: ``json.loads(polars.read_parquet_metadata(
  path)["units"])``.

Text signals (String ports) are left out of CSV and MAT, which hold numbers.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np

from .errors import InputError
from .recorder import Log, load_log

FORMATS = ("csv", "mat", "parquet")
_ELEMENT = re.compile(r"^(.*)\[(\d+)\]$")


def element_of(name: str) -> tuple[str, int | None]:
    """``"q[3]"`` -> ``("q", 3)``; a name without an index -> ``(name, None)``."""
    match = _ELEMENT.match(name)
    return (match.group(1), int(match.group(2))) if match else (name, None)


def fmi_name(column: str) -> str:
    """A log column's FMI-style name: ``plant.q[0]`` -> ``plant.q[1]``; a scalar's is its own."""
    base, index = element_of(column)
    return column if index is None else f"{base}[{index + 1}]"


def columns(log: Log) -> tuple[list[str], list[str], np.ndarray]:
    """The log's numeric columns as FMI names, their units and the values (rows x columns), time first."""
    names, units, values = ["time"], ["s"], [np.asarray(log.t, dtype=float)]
    for signal in log.signals:
        info = log.layout[signal]
        if info.get("kind") == "String":
            continue
        data = np.asarray(log[signal], dtype=float).reshape(len(log), -1)
        for i, column in enumerate(info["columns"]):
            names.append(fmi_name(column))
            units.append(info.get("unit", ""))
            values.append(data[:, i])
    return names, units, np.column_stack(values)


def write_csv(log: Log, path: Path) -> Path:
    """The log as CSV: a header of ``name [unit]``, a row per recorded tick."""
    names, units, values = columns(log)
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow([f"{n} [{u}]" if u else n for n, u in zip(names, units, strict=True)])
        for row in values:
            writer.writerow([repr(float(v)) for v in row])
    return path


def _char_matrix(texts: list[str]) -> np.ndarray:
    width = max(1, *(len(t) for t in texts))
    return np.array([t.ljust(width) for t in texts])


def write_mat(log: Log, path: Path) -> Path:
    """The log in Dymola's result format 1.1 ("binNormal": a row per variable's name, a row per time), MATLAB 4."""
    from scipy.io import savemat

    names, units, values = columns(log)
    descriptions = ["Time in [s]"] + [f"[{u}]" if u else "" for u in units[1:]]
    # dataInfo: every variable in data_2 (a trajectory), at column i + 1; time is column 1.
    info = np.zeros((len(names), 4), dtype=np.int32)
    info[:, 0] = 2
    info[:, 1] = np.arange(1, len(names) + 1)
    info[:, 3] = -1  # interpolated between the points
    info[0, 0] = 0  # time: the abscissa
    content = {
        "Aclass": _char_matrix(["Atrajectory", "1.1", "", "binNormal"]),
        "name": _char_matrix(names),
        "description": _char_matrix(descriptions),
        "dataInfo": info,
        "data_2": values,
    }
    savemat(str(path), content, format="4")
    return path


def write_parquet(log: Log, path: Path) -> Path:
    """The log as one Parquet file: ``time`` first, FMI names, each field's unit in its metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    names, units, values = columns(log)
    import json

    fields = [pa.field(n, pa.float64(), metadata={"unit": u}) for n, u in zip(names, units, strict=True)]
    schema = pa.schema(fields, metadata={"units": json.dumps(dict(zip(names, units, strict=True)))})
    table = pa.Table.from_arrays([pa.array(values[:, j]) for j in range(values.shape[1])], schema=schema)
    pq.write_table(table, path)
    return path


WRITERS = {"csv": write_csv, "mat": write_mat, "parquet": write_parquet}


def export_run(run: Path | str, fmt: str, out: Path | str | None = None, cases: list[str] | None = None) -> list[Path]:
    """Each case's log of a result folder (``cosim run``'s) in ``fmt``, as ``<out>/<case>.<fmt>``.

    Raises
    ------
    InputError
        For an unknown format, a folder with no ``summary.json``, or a case it does not hold.
    """
    from .results import StudyResult

    if fmt not in WRITERS:
        raise InputError(f"--format {fmt!r}: one of {', '.join(FORMATS)}")
    run = Path(run)
    if not (run / "summary.json").is_file():
        raise InputError(f"{run}: not a result folder (no summary.json)")
    result = StudyResult.read(run)
    unknown = [c for c in cases or [] if c not in result.logs]
    if unknown:
        raise InputError(f"{run}: no log for case {unknown[0]!r}; the logs: {', '.join(result.logs)}")
    target = Path(out) if out is not None else run / "export"
    target.mkdir(parents=True, exist_ok=True)
    return [WRITERS[fmt](load_log(result.logs[c]), target / f"{c}.{fmt}") for c in cases or list(result.logs)]
