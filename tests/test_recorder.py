"""Recorder round trip, decimation, chunking and survival of a failed run."""

from __future__ import annotations

import json
import os

import numpy as np
import pandas as pd
import pytest

from cosim import Diagram, FmuBlock, Master, Recorder, load_log
from cosim.errors import InputError, LogDamaged, RunError
from cosim.library import Sine

from .helpers import Raiser


def _diagram(msd_fmu):
    d = Diagram()
    d.add(FmuBlock("plant", msd_fmu[3], parameters={"x0": 0.1}))
    d.add(Sine("f", amplitude=[1.0], frequency=1.0, unit="N"))
    d.connect("f.y", "plant.F")
    return d


def test_round_trip_with_units_metadata_and_decimation(msd_fmu, tmp_path):
    built = _diagram(msd_fmu).build()
    recorder = Recorder(
        tmp_path / "log",
        built,
        ["plant.*", "f.y"],
        decimation=3,
        chunk_rows=7,
        metadata={"seed": 7, "study_sha256": "abc"},
    )
    master = Master(built, 1e-3)
    expected = []
    original = recorder.sample

    def sample(k, t):
        original(k, t)
        expected.append((k, t, built.memory[built.slices["plant.x"]][0]))

    recorder.sample = sample
    with recorder:
        master.run(0.1, recorder=recorder)
    log = load_log(tmp_path / "log")
    ks, ts, xs = map(np.array, zip(*expected, strict=True))
    assert list(log.tick) == list(range(0, 101, 3)) == list(ks)
    assert np.array_equal(log.t, ts) and np.array_equal(log["plant.x"], xs)
    assert log.units["plant.v"] == "m/s" and log.units["f.y"] == "N"
    assert log.metadata["seed"] == 7 and log.metadata["study_sha256"] == "abc"
    assert "f.dy" not in log
    assert len(list((tmp_path / "log").glob("part-*.parquet"))) == 5  # 34 rows in chunks of 7
    frame = pd.read_parquet(tmp_path / "log")
    assert {"t", "tick", "plant.x", "plant.E", "f.y"} <= set(frame.columns)
    assert len(frame) == 34


def test_vector_signals_come_back_as_columns(tmp_path):
    from cosim.library import Constant

    d = Diagram()
    d.add(Constant("c", value=[1.0, 2.0, 3.0], unit="rad"))
    built = d.build()
    with Recorder(tmp_path / "log", built) as recorder:
        Master(built, 0.1).run(0.2, recorder=recorder)
    log = load_log(tmp_path / "log")
    assert log["c.y"].shape == (3, 3)
    assert np.array_equal(log["c.y"][0], [1.0, 2.0, 3.0])
    schema_meta = json.loads(
        __import__("pyarrow.parquet")
        .parquet.read_schema(next((tmp_path / "log").glob("part-*.parquet")))
        .metadata[b"cosim"]
    )
    assert schema_meta["signals"]["c.y"]["columns"] == ["c.y[0]", "c.y[1]", "c.y[2]"]


def _sine_and_constant(tmp_path) -> tuple:
    """A two-column sine and a constant, built, and their recorder in parts of 80 rows."""
    from cosim.library import Constant

    d = Diagram()
    d.add(Sine("s", amplitude=[1.0, 2.0], frequency=3.0, unit="m"))
    d.add(Constant("c", value=[5.0], unit="m"))
    built = d.build()
    return built, Recorder(tmp_path / "log", built, chunk_rows=80)


def test_the_last_rows_come_from_the_last_part_alone_and_match_the_whole_columns(tmp_path):
    """``log.last`` gives each signal's last row, as the whole column's last row, reading the last part
    alone: the earlier parts may go missing once the log is open."""
    built, recorder = _sine_and_constant(tmp_path)
    with recorder:
        Master(built, 1e-3).run(0.5, recorder=recorder)
    log = load_log(tmp_path / "log")
    expected = {signal: log[signal].reshape(len(log), -1)[-1] for signal in ("s.y", "c.y")}
    parts = sorted((tmp_path / "log").glob("part-*.parquet"))
    assert len(parts) == 7  # 501 rows in chunks of 80
    for part in parts[:-1]:
        part.unlink()
    last = log.last(["s.y", "c.y"])
    assert np.array_equal(last["s.y"], expected["s.y"]) and np.array_equal(last["c.y"], expected["c.y"])
    assert last["s.y"].shape == (2,) and last["c.y"].shape == (1,)
    with pytest.raises(LogDamaged, match="log part part-00000.parquet cannot be read"):  # a whole column needs them
        log["s.y"]
    with pytest.raises(KeyError, match="was not recorded"):
        log.last(["s.z"])


def test_log_survives_an_exception_mid_run(tmp_path):
    d = Diagram()
    d.add(Raiser("r", at=0.05))
    built = d.build()
    with pytest.raises(RunError), Recorder(tmp_path / "log", built, chunk_rows=16) as recorder:
        Master(built, 1e-3).run(1.0, recorder=recorder)
    log = load_log(tmp_path / "log")
    assert list(log.tick) == list(range(50))  # every tick before the failing one
    assert not list((tmp_path / "log").glob(".*tmp"))


def test_unknown_signal_pattern_is_bad_input(tmp_path, msd_fmu):
    built = _diagram(msd_fmu).build()
    with pytest.raises(InputError, match="no recorded signal matches 'plant.xx'; did you mean 'plant.x'"):
        Recorder(tmp_path / "log", built, ["plant.xx"])


def test_recorder_does_not_overwrite_an_existing_log(tmp_path):
    from cosim.library import Constant

    d = Diagram()
    d.add(Constant("c"))
    built = d.build()
    with Recorder(tmp_path / "log", built) as recorder:
        Master(built, 0.1).run(0.1, recorder=recorder)
    with pytest.raises(InputError, match="already holds a log"):
        Recorder(tmp_path / "log", built)
    assert len(load_log(tmp_path / "log")) == 2


def test_parts_written_behind_the_run_come_back_complete_and_in_order(tmp_path):
    """The writer thread takes each chunk while sampling goes on: 1001 rows in 13 parts, none lost or reordered."""
    built, recorder = _sine_and_constant(tmp_path)
    with recorder:
        Master(built, 1e-3).run(1.0, recorder=recorder)
        assert not recorder.closed  # the master samples the recorder; its owner closes it
    assert recorder.closed and recorder.rows_written == 1001
    log = load_log(tmp_path / "log")
    assert list(log.tick) == list(range(1001))
    assert np.allclose(log["s.y"][:, 1], 2.0 * np.sin(2 * np.pi * 3.0 * log.t))
    assert len(list((tmp_path / "log").glob("part-*.parquet"))) == 13
    assert not list((tmp_path / "log").glob(".*tmp"))


def test_a_failing_part_write_is_reported_at_close_and_earlier_parts_stay(tmp_path, monkeypatch):
    from cosim.library import Constant

    d = Diagram()
    d.add(Constant("c", value=[1.0], unit="m"))
    built = d.build()
    recorder = Recorder(tmp_path / "log", built, chunk_rows=10)
    real_write = recorder._write

    def write(chunk, n, final):
        if final.name == "part-00002.parquet":
            raise OSError("disk full")
        return real_write(chunk, n, final)

    monkeypatch.setattr(recorder, "_write", write)
    with pytest.raises(RunError, match="disk full"), recorder:
        Master(built, 1e-3).run(0.05, recorder=recorder)
    assert sorted(p.name for p in (tmp_path / "log").glob("part-*.parquet")) == [
        "part-00000.parquet",
        "part-00001.parquet",
    ]


def test_the_plot_envelope_keeps_every_extreme_in_time_order():
    from cosim.report import envelope

    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 10.0, 20001)
    y = np.sin(t) + 0.01 * rng.normal(size=t.size)
    y[12345] = 5.0  # a one-sample spike
    t_out, y_out = envelope(t, y, points=500)
    assert len(t_out) <= 2 * 500 + 40 and np.all(np.diff(t_out) >= 0)
    assert y_out.max() == 5.0 and y_out.min() == y.min()
    assert set(zip(t_out.tolist(), y_out.tolist(), strict=True)) <= set(zip(t.tolist(), y.tolist(), strict=True))
    short = np.arange(10.0)
    assert envelope(short, short, points=500)[1] is short


def test_ctrl_c_at_any_moment_leaves_every_tick_once(tmp_path):
    """Real SIGINTs at random moments of a run with tiny chunks: the log is every tick up to the stop, once."""
    import signal
    import threading

    from cosim.errors import Interrupted
    from cosim.library import Constant

    rng = np.random.default_rng(1)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)  # also where a shell ignores SIGINT
    try:
        for attempt in range(40):
            d = Diagram()
            d.add(Constant("c", value=[1.0, 2.0]))
            built = d.build()
            recorder = Recorder(tmp_path / f"log{attempt}", built, chunk_rows=7)
            timer = threading.Timer(rng.uniform(0.01, 0.05), os.kill, (os.getpid(), signal.SIGINT))
            timer.start()
            with pytest.raises(Interrupted):
                Master(built, 1e-3).run(3600.0, recorder=recorder)
            timer.join()
            recorder.close()  # the caller closes the recorder (the runner does, on every way out)
            log = load_log(tmp_path / f"log{attempt}")
            assert len(log) > 0 and list(log.tick) == list(range(len(log))), attempt
    finally:
        signal.signal(signal.SIGINT, previous)


def test_a_recorder_never_sampled_starts_no_writer_thread(tmp_path):
    from cosim.library import Constant

    d = Diagram()
    d.add(Constant("c"))
    built = d.build()
    # Its own executor, not the thread list: another test's writer thread may still be winding down.
    with Recorder(tmp_path / "log", built) as recorder:
        assert recorder._writer is None
    assert recorder.closed and recorder.rows_written == 0 and recorder._writer is None
