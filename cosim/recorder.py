"""The recorder: a sink that streams sampled signals to disk in chunks.

The log is a folder of Parquet files (``part-00000.parquet``, ...), one per
chunk, each written to a hidden temporary name and renamed when complete, so
a run that dies keeps every chunk it finished and readers never see half a
file. Every part carries the same self-description: units as field
metadata, and under the schema key ``cosim`` the signal layout and the run's
metadata (study hash, FMU hashes, package versions, seed). ``pandas.read_parquet``
reads the folder as one table; :func:`load_log` returns named arrays.
"""

from __future__ import annotations

import fnmatch
import json
import os
import signal as posix_signals
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .cache import sha256_file
from .diagram import BuiltDiagram
from .errors import InputError, LogDamaged, RecorderError, closest

META_KEY = b"cosim"


@dataclass(frozen=True)
class Column:
    """One recorded scalar: an element of an output port."""

    name: str
    signal: str
    index: int
    unit: str
    kind: str = "Float64"  # the port's type: the column's type in the log


# A port kind's numpy type in a log (Boolean as bool; FMI enumerations as their Int64 values).
KIND_DTYPES = {
    "Float64": np.float64,
    "Float32": np.float32,
    "Int8": np.int8,
    "UInt8": np.uint8,
    "Int16": np.int16,
    "UInt16": np.uint16,
    "Int32": np.int32,
    "UInt32": np.uint32,
    "Int64": np.int64,
    "UInt64": np.uint64,
    "Enumeration": np.int64,
    "Boolean": np.bool_,
}


def select_signals(built: BuiltDiagram, patterns: list[str] | None) -> list[str]:
    """Output endpoints matching ``patterns`` (``"plant.*"``, ``"ctrl.u"``; default all).

    Raises
    ------
    InputError
        For a pattern that matches nothing, with the closest signal names.
    """
    names = list(built.slices) + list(built.strings)
    if not patterns:
        return names
    chosen: list[str] = []
    for pattern in patterns:
        matched = [n for n in names if fnmatch.fnmatchcase(n, pattern)]
        if not matched:
            raise InputError(f"no recorded signal matches '{pattern}'" + closest(pattern, names))
        chosen += [n for n in matched if n not in chosen]
    return chosen


def declared_bonds(built: BuiltDiagram) -> dict[str, dict[str, str]]:
    """The power bonds the blocks declare, as recorded signals.

    Keyed by the effort port (``"plant.tau_cmd"``); an input port stands for
    the output wired to it, so ``{"effort": "motors.tau_m", "flow": "plant.omega_m"}``.
    """

    def signal(endpoint: str) -> str:
        return built.wires.get(endpoint, endpoint)

    bonds = {}
    for block in built.blocks:
        for port in (*block.inputs, *block.outputs):
            if port.role == "effort" and port.pair:
                endpoint = f"{block.name}.{port.name}"
                bonds[endpoint] = {"effort": signal(endpoint), "flow": signal(f"{block.name}.{port.pair}")}
    return bonds


class Recorder:
    """Samples the master's signal memory and writes chunks.

    Parameters
    ----------
    folder
        The log folder (created; must not hold parts already).
    built
        The diagram whose memory is sampled.
    signals
        Patterns of output endpoints to record (default: every output).
    decimation
        Record every ``decimation``-th tick.
    chunk_rows
        Rows per part file.
    metadata
        JSON-serialisable facts stored with every part.
    """

    def __init__(
        self,
        folder: Path | str,
        built: BuiltDiagram,
        signals: list[str] | None = None,
        decimation: int = 1,
        chunk_rows: int = 10_000,
        metadata: dict[str, Any] | None = None,
    ):
        import pyarrow as pa

        if decimation < 1 or chunk_rows < 1:
            raise InputError("record.decimation and record.chunk_rows must be >= 1")
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        if holds_log(self.folder):
            raise InputError(f"{self.folder} already holds a log; choose another output folder")
        self.decimation = decimation
        self.chunk_rows = chunk_rows
        self._memory = built.memory
        self.columns: list[Column] = []
        self.text_columns: list[Column] = []  # String signals: sampled from their own arrays, not the memory
        self._text_sources: list[tuple[np.ndarray, int]] = []
        index: list[int] = []
        layout = {}
        for signal in select_signals(built, signals):
            port = built.ports[signal]
            size = port.size
            names = [signal] if size == 1 else [f"{signal}[{i}]" for i in range(size)]
            layout[signal] = {"unit": port.unit, "size": size, "columns": names, "role": port.role}
            if port.kind != "Float64":
                layout[signal]["kind"] = port.kind
            for i, name in enumerate(names):
                column = Column(name, signal, i, port.unit, port.kind)
                if port.kind == "String":
                    self.text_columns.append(column)
                    self._text_sources.append((built.strings[signal], i))
                else:
                    self.columns.append(column)
                    index.append(built.slices[signal].start + i)
        self._index = np.asarray(index, dtype=np.intp)
        self._values = np.empty((chunk_rows, len(index)))
        self._ticks = np.empty(chunk_rows, dtype=np.int64)
        self._times = np.empty(chunk_rows)
        self._texts = [[""] * chunk_rows for _ in self.text_columns]
        self._rows = list(self._values)  # row views made once: a view per sample costs more than the copy
        contiguous = len(index) > 0 and np.array_equal(self._index, np.arange(index[0], index[0] + len(index)))
        self._span = slice(index[0], index[0] + len(index)) if contiguous else None
        self._spare: tuple | None = None  # the other chunk buffer, once its write has finished
        self._writing: Future | None = None
        self._failed = False
        self._writer: ThreadPoolExecutor | None = None  # started by the first part: a recorder never used holds none
        self._row = 0
        self._part = 0
        self.rows_written = 0
        self.closed = False
        # What has landed, part by part (names, rows, ticks, times, checksums); "complete" once closed.
        self._manifest: dict[str, Any] = {"format": 1, "decimation": decimation, "parts": [], "complete": False}
        # the wiring (input -> output) with the log: an audit can find what a block read
        meta = {"signals": layout, "bonds": declared_bonds(built), "wires": dict(built.wires), **(metadata or {})}
        fields = [pa.field("tick", pa.int64()), pa.field("t", pa.float64(), metadata={"unit": "s"})]
        fields += [
            pa.field(
                c.name,
                pa.from_numpy_dtype(np.dtype(KIND_DTYPES[c.kind])),
                metadata={"unit": c.unit, "signal": c.signal},
            )
            for c in self.columns
        ]
        fields += [
            pa.field(c.name, pa.string(), metadata={"unit": c.unit, "signal": c.signal}) for c in self.text_columns
        ]
        self._schema = pa.schema(fields, metadata={META_KEY: json.dumps(meta, default=str)})

    def sample(self, k: int, t: float) -> None:
        """Copy the recorded signals at tick ``k`` into the current chunk."""
        row = self._row
        if self._span is not None:  # one contiguous block of memory: a slice copy
            self._rows[row][:] = self._memory[self._span]
        else:
            self._memory.take(self._index, out=self._rows[row])
        self._ticks[row] = k
        self._times[row] = t
        for texts, (source, i) in zip(self._texts, self._text_sources, strict=True):
            texts[row] = source[i]
        self._row = row + 1
        if self._row == self.chunk_rows:
            self.flush()

    def flush(self, last: bool = False) -> None:
        """Hand the rows sampled since the last flush to the writer thread, as one part file.

        Arrow encodes and writes the part with the GIL released, so the run
        goes on on another core while it is written; sampling continues into
        the other of two chunk buffers (none is made for the ``last`` part,
        after which nothing is sampled). Parts are written in order, each
        under a hidden name and then renamed, so a reader never sees half a part.
        """
        if self._row == 0 or self._failed:  # after a failed write no later part: a log with a hole misleads
            return
        self._wait()  # at most one part in flight: its buffers come back
        # Handing the chunk over and swapping buffers is one step: a Ctrl-C between the two
        # would have the chunk written twice (or never) by the flush on close.
        with _ctrl_c_deferred():
            n, chunk = self._row, (self._ticks, self._times, self._values, self._texts)
            part = self.folder / f"part-{self._part:05d}.parquet"
            if self._writer is None:
                self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="cosim-recorder")
            self._writing = self._writer.submit(self._write, chunk, n, part)
            self._part += 1
            self._row = 0
            if last:
                return
            if self._spare is None:
                self._spare = (
                    np.empty_like(self._ticks),
                    np.empty_like(self._times),
                    np.empty_like(self._values),
                    [list(texts) for texts in self._texts],
                )
            self._ticks, self._times, self._values, self._texts = self._spare
            self._rows = list(self._values)
            self._spare = chunk

    def _write(self, chunk: tuple, n: int, final: Path) -> int:
        import pyarrow as pa
        import pyarrow.parquet as pq

        ticks, times, values, texts = chunk
        arrays = [_arrow_column(ticks[:n], np.int64), _arrow_column(times[:n], np.float64)]
        arrays += [_arrow_column(values[:n, j], KIND_DTYPES[c.kind]) for j, c in enumerate(self.columns)]
        arrays += [pa.array(column[:n], type=pa.string()) for column in texts]
        table = pa.Table.from_arrays(arrays, schema=self._schema)
        partial = self.folder / f".{final.name}.tmp"  # hidden: readers skip it
        try:
            # Dictionary encoding for the text columns only: on sampled floats it finds no repeats, and
            # trying costs 2.6 times the rest of the write (a Figure-5 part: 42 ms against 16.5 ms)
            # for a larger file.
            pq.write_table(table, partial, use_dictionary=[c.name for c in self.text_columns])
            os.replace(partial, final)
            self._land(final, ticks, times, n)
        except OSError as exc:
            # The run stops; its log holds every row before this part (the time is the part's first).
            raise RecorderError(
                f"writing log part {final.name} (t = {times[0]:.6g} .. {times[n - 1]:.6g} s) failed: "
                f"{exc.strerror or exc}",
                tick=int(ticks[0]),
                time=float(times[0]),
            ) from exc
        return n

    def _land(self, final: Path, ticks: np.ndarray, times: np.ndarray, n: int) -> None:
        """List a part that has landed in the manifest (never before: the manifest lists no ghost)."""
        self._manifest["parts"].append(
            {
                "name": final.name,
                "rows": n,
                "first_tick": int(ticks[0]),
                "last_tick": int(ticks[n - 1]),
                "t": [float(times[0]), float(times[n - 1])],
                "sha256": sha256_file(final),
            }
        )
        write_manifest(self.folder, self._manifest)

    def _wait(self) -> None:
        """Wait for the part in flight; count its rows, or raise its error.

        Interrupted while waiting (Ctrl-C), the part stays in flight: the next
        wait, on close, finds it there.
        """
        writing = self._writing
        if writing is None:
            return
        try:
            written = writing.result()
        except BaseException:
            if writing.done():  # the write itself failed: raised once, here; the parts before it stay
                self._writing, self._failed = None, True
            raise
        self._writing = None
        self.rows_written += written

    def close(self) -> None:
        """Flush what is left and wait until every part is on disk; the log is complete."""
        if not self.closed:
            self.closed = True
            try:
                self.flush(last=True)
                self._wait()
                self._manifest["complete"] = True
                write_manifest(self.folder, self._manifest)
            finally:
                if self._writer is not None:
                    self._writer.shutdown(wait=True)

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc) -> None:
        """Close on every way out (a failed or interrupted run keeps every finished part)."""
        self.close()


class LogParts:
    """A log's Parquet parts, read column by column when a signal is asked for.

    Each part's footer is parsed once, here; a read then takes only the
    columns it names (the footer says where they are), so a metric's signal
    from a ten-minute log costs that signal's memory, not the log's. A part
    whose footer or columns cannot be read is named (:class:`LogDamaged`).
    """

    def __init__(self, folder: Path, parts: list[Path], footers: list | None = None):
        self.folder, self.parts = folder, parts
        self._footers = footers if footers is not None else [self._footer(part) for part in parts]
        self._schema = None  # the first part's Arrow schema, made once (0.1 ms a read otherwise)

    def _footer(self, part: Path):
        import pyarrow as pa
        import pyarrow.parquet as pq

        try:
            return pq.read_metadata(part)
        except (pa.ArrowInvalid, OSError) as exc:
            raise self._unreadable(part, exc) from None

    def _unreadable(self, part: Path, exc: Exception) -> LogDamaged:
        return LogDamaged(f"{self.folder}: log part {part.name} cannot be read ({exc}): truncated or damaged")

    @property
    def schemas(self) -> list:
        """Each part's Arrow schema (with the log's metadata)."""
        return [footer.schema.to_arrow_schema() for footer in self._footers]

    @property
    def rows(self) -> int:
        return sum(footer.num_rows for footer in self._footers)

    def tables(self, names: list[str] | None = None) -> list:
        """Each part's table of those columns (all of them for None), one read per part."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        tables = []
        for part, footer in zip(self.parts, self._footers, strict=True):
            try:
                tables.append(pq.ParquetFile(part, metadata=footer).read(columns=names))
            except (pa.ArrowInvalid, OSError) as exc:
                raise self._unreadable(part, exc) from None
        return tables

    def columns(self, names: list[str]) -> dict:
        """Those columns over every part, as Arrow ChunkedArrays (one chunk per part)."""
        import pyarrow as pa

        tables = self.tables(names)
        if self._schema is None:
            self._schema = self._footers[0].schema.to_arrow_schema()
        schema = self._schema
        return {
            name: pa.chunked_array([c for t in tables for c in t.column(name).chunks], type=schema.field(name).type)
            for name in names
        }

    def column(self, name: str):
        """One column over every part, as an Arrow ChunkedArray."""
        return self.columns([name])[name]

    def split(self) -> list[LogParts]:
        """One LogParts per part, in order (their footers shared, not read again)."""
        return [LogParts(self.folder, [p], [f]) for p, f in zip(self.parts, self._footers, strict=True)]

    def last_part(self) -> LogParts:
        """The last part that holds rows, alone (the footers say which: nothing is read).

        Raises
        ------
        ValueError
            If no part holds a row.
        """
        for part, footer in zip(reversed(self.parts), reversed(self._footers), strict=True):
            if footer.num_rows:
                return LogParts(self.folder, [part], [footer])
        raise ValueError(f"{self.folder}: the log holds no rows")

    def read(self):
        """The whole log as one Arrow table."""
        import pyarrow as pa

        return pa.concat_tables(self.tables())


class Log:
    """A recorded run read back: named arrays, units and metadata.

    ``log["plant.q"]`` is an array of shape (rows,) for a scalar signal and
    (rows, size) for a vector one; ``log.t`` and ``log.tick`` are the times
    and ticks of the rows. A log from :func:`load_log` reads a signal's
    columns from disk when it is asked for (:class:`LogParts`), so memory
    stays that of the signals in use; ``table()`` reads it all.
    """

    def __init__(self, table: Any, meta: dict[str, Any]):
        self._table = table  # a pyarrow Table, or the LogParts it is read from
        self.metadata = meta
        self.layout: dict[str, dict[str, Any]] = meta.get("signals", {})
        self.t = self._column("t")
        self.tick = self._column("tick")

    @property
    def signals(self) -> list[str]:
        """The recorded signal names."""
        return list(self.layout)

    @property
    def units(self) -> dict[str, str]:
        """Unit of each signal."""
        return {name: info["unit"] for name, info in self.layout.items()}

    def __len__(self) -> int:
        return len(self.t)

    def __contains__(self, signal: str) -> bool:
        return signal in self.layout

    def __getitem__(self, signal: str) -> np.ndarray:
        self._check_recorded([signal])
        return self._from(self._table, [signal])[signal]

    def last(self, signals: list[str]) -> dict[str, np.ndarray]:
        """Each signal's last row (an array of its size), read from the log's last part alone.

        What an audit's verdict needs of its on-line monitor: the figures at the run's end, which
        cost one part's columns however long the run was.

        Raises
        ------
        ValueError
            If the log holds no rows.
        """
        self._check_recorded(signals)
        source = self._table
        if isinstance(source, LogParts):
            source = source.last_part()
        elif source.num_rows == 0:
            raise ValueError("the log holds no rows")
        rows = source.rows if isinstance(source, LogParts) else source.num_rows
        return {signal: values.reshape(rows, -1)[-1] for signal, values in self._from(source, signals).items()}

    def chunks(self, signals: list[str]):
        """The signals part by part: ``(first_row, {signal: rows x size array})`` in row order.

        A streaming reduction over a long log holds one part's rows at a time
        (a log held in memory is one chunk).
        """
        self._check_recorded(signals)
        pieces = self._table.split() if isinstance(self._table, LogParts) else [self._table]
        first = 0
        for piece in pieces:
            rows = piece.rows if isinstance(piece, LogParts) else piece.num_rows
            yield first, {signal: values.reshape(rows, -1) for signal, values in self._from(piece, signals).items()}
            first += rows

    def _check_recorded(self, signals: list[str]) -> None:
        for signal in signals:
            if signal not in self.layout:
                raise KeyError(f"signal '{signal}' was not recorded" + closest(signal, self.layout))

    def _from(self, source: Any, signals: list[str]) -> dict[str, np.ndarray]:
        """Signals' values from a Table or LogParts: every column of them in one read of each part."""
        wanted = list(dict.fromkeys(c for signal in signals for c in self.layout[signal]["columns"]))
        if isinstance(source, LogParts):
            arrays = source.columns(wanted)
            columns = {c: self._numpy(arrays[c]) for c in wanted}
        else:
            columns = {c: self._numpy(source.column(c)) for c in wanted}
        out = {}
        for signal in signals:
            values = [columns[c] for c in self.layout[signal]["columns"]]
            out[signal] = values[0] if len(values) == 1 else np.column_stack(values)
        return out

    def _column(self, name: str) -> np.ndarray:
        return self._numpy(self._table.column(name))

    @staticmethod
    def _numpy(chunked: Any) -> np.ndarray:
        """One column as numpy, read from its buffer: Arrow's to_numpy imports pandas (0.2 s) first."""
        import pyarrow as pa

        column = chunked.combine_chunks()
        if column.null_count or pa.types.is_string(column.type):  # text, or never written by the recorder
            return column.to_numpy(zero_copy_only=False)
        if column.type == pa.bool_():  # bit-packed
            bits = np.frombuffer(column.buffers()[1], dtype=np.uint8)
            values = np.unpackbits(bits, bitorder="little", count=column.offset + len(column))[column.offset :]
            values = values.astype(bool)
            values.flags.writeable = False
            return values
        dtype = np.dtype(column.type.to_pandas_dtype())
        values = np.frombuffer(
            column.buffers()[1], dtype=dtype, count=len(column), offset=column.offset * dtype.itemsize
        )
        values.flags.writeable = False  # a view of the log itself, as to_numpy's would be
        return values

    def table(self):
        """The whole log as one pyarrow Table (every column in memory)."""
        return self._table.read() if isinstance(self._table, LogParts) else self._table

    def _repr_html_(self) -> str:
        from .display import log_html

        return log_html(self)

    def __repr__(self) -> str:
        case = self.metadata.get("case")
        return f"<Log{f' of case {case}' if case else ''}: {len(self)} rows, {len(self.layout)} signals>"

    def column_units(self) -> dict[str, str]:
        """Each column's unit (``plant.q[0]`` -> ``rad``; ``t`` in s, ``tick`` none)."""
        units = {"tick": "", "t": "s"}
        for info in self.layout.values():
            units.update({column: info.get("unit", "") for column in info["columns"]})
        return units

    def to_pandas(self, time_index: bool = True):
        """The whole log as a pandas DataFrame: a column per scalar (the log's names, ``plant.q[0]``).

        Indexed by time (``time``, s) unless ``time_index`` is False (then ``t``
        is a column), ``tick`` a column. pandas keeps no per-column metadata,
        so the units are in ``frame.attrs["units"]`` (column -> unit).
        """
        frame = self.table().to_pandas()
        units = self.column_units()
        if time_index:
            frame = frame.set_index("t")
            frame.index.name = "time"
            units.pop("t")
        frame.attrs["units"] = {c: units.get(c, "") for c in frame.columns}
        if time_index:
            frame.attrs["units"]["time"] = "s"
        return frame


def holds_log(folder: Path) -> bool:
    """Whether ``folder`` already holds (part of) a log."""
    return any(folder.glob("part-*.parquet"))


@contextmanager
def _ctrl_c_deferred():
    """Hold SIGINT back over a few statements that must not be split (POSIX; elsewhere a no-op)."""
    if not hasattr(posix_signals, "pthread_sigmask"):
        yield
        return
    previous = posix_signals.pthread_sigmask(posix_signals.SIG_BLOCK, {posix_signals.SIGINT})
    try:
        yield
    finally:
        posix_signals.pthread_sigmask(posix_signals.SIG_SETMASK, previous)


def _arrow_column(values: np.ndarray, dtype: type):
    """An Arrow array of a numpy column, from its buffer (pa.array would import pandas, 0.2 s)."""
    import pyarrow as pa

    if dtype is np.bool_:  # Arrow packs booleans into bits, least significant first
        bits = np.packbits(np.asarray(values) != 0, bitorder="little")
        return pa.Array.from_buffers(pa.bool_(), len(values), [None, pa.py_buffer(bits)])
    values = np.ascontiguousarray(values, dtype=dtype)
    return pa.Array.from_buffers(pa.from_numpy_dtype(values.dtype), len(values), [None, pa.py_buffer(values)])


MANIFEST = "_manifest.json"  # "_": pandas, pyarrow and polars skip it when they read the folder


def write_manifest(folder: Path, manifest: dict[str, Any]) -> None:
    """Write a log's ``manifest.json`` atomically (a reader sees the old one or the new one)."""
    partial = folder / f".{MANIFEST}.tmp"
    partial.write_text(json.dumps(manifest, indent=1) + "\n")
    os.replace(partial, folder / MANIFEST)


def _read_manifest(folder: Path) -> dict[str, Any] | None:
    path = folder / MANIFEST
    if not path.is_file():
        return None  # a log from before manifests: its parts' ticks are still checked
    try:
        manifest = json.loads(path.read_text())
        assert isinstance(manifest, dict) and isinstance(manifest.get("parts"), list)
        return manifest
    except (json.JSONDecodeError, AssertionError):
        raise LogDamaged(f"{path}: unreadable; the log cannot be verified") from None


def _verify_parts(folder: Path, parts: list[Path], manifest: dict[str, Any] | None) -> None:
    """The parts on disk are those the manifest lists, unchanged: none missing, added or rewritten."""
    if manifest is None:
        return
    listed = [entry["name"] for entry in manifest["parts"]]
    present = [p.name for p in parts]
    missing = [name for name in listed if name not in present]
    if missing:
        raise LogDamaged(
            f"{folder}: log part {missing[0]} is missing ({len(missing)} of the {len(listed)} parts written); "
            "the log covers only part of the run"
        )
    extra = [name for name in present if name not in listed]
    # A log still being written lists a part only once it has landed: a part after the listed ones may
    # be on disk a moment before its entry. Anywhere else, or once the log is complete, it is foreign.
    landing = not manifest.get("complete") and extra == present[len(listed) :] and len(extra) == 1
    if extra and not landing:
        raise LogDamaged(f"{folder}: log part {extra[0]} is not one the run wrote (not in {MANIFEST})")
    for entry, part in zip(manifest["parts"], parts[: len(listed)], strict=True):
        if sha256_file(part) != entry["sha256"]:
            raise LogDamaged(
                f"{folder}: log part {part.name} (t = {entry['t'][0]:.6g} .. {entry['t'][1]:.6g} s) has changed "
                "or been truncated since it was written (its checksum differs)"
            )


def _check_ticks(folder: Path, parts: list[Path], tables: list) -> None:
    """Ticks rise strictly through the parts, in file order: a doubled or reordered part shows here."""
    last, last_part = -1, None
    for part, table in zip(parts, tables, strict=True):
        ticks = Log._numpy(table.column("tick"))
        if len(ticks) and ticks[0] <= last:
            raise LogDamaged(
                f"{folder}: log part {part.name} starts at tick {ticks[0]}, not after {last_part}'s last tick "
                f"{last}: a doubled or out-of-order part"
            )
        if len(ticks) > 1 and np.any(np.diff(ticks) <= 0):
            raise LogDamaged(f"{folder}: log part {part.name}: its ticks do not rise (rows doubled or reordered)")
        if len(ticks):
            last, last_part = int(ticks[-1]), part.name


def load_log(folder: Path | str) -> Log:
    """Read a log folder written by :class:`Recorder`, verified against its manifest.

    Raises
    ------
    FileNotFoundError
        If the folder holds no complete part.
    LogDamaged
        If a part is missing, added, changed, truncated, doubled or out of
        order (an input error: exit 2), naming the part.
    """

    folder = Path(folder)
    parts = sorted(folder.glob("part-*.parquet"))
    if not parts:
        raise FileNotFoundError(f"{folder} holds no log parts")
    manifest = _read_manifest(folder)
    _verify_parts(folder, parts, manifest)
    source = LogParts(folder, parts)  # every footer parsed once, for all that follows
    _check_ticks(folder, parts, source.tables(["tick"]))
    schema, *others = source.schemas
    for part, other in zip(parts[1:], others, strict=True):  # columns are read part by part: all must match
        if not other.equals(schema, check_metadata=False):
            raise LogDamaged(f"{folder}: the log parts do not have the same columns ({part.name} differs)")
    meta = json.loads(schema.metadata[META_KEY])
    log = Log(source, meta)
    log.complete = manifest is None or bool(manifest.get("complete"))
    return log
