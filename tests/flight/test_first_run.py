"""The first run's pieces (docs/decisions.md #89, #99): the CSV writer writes pandas' bytes,
the cache check, the compile step on a warm cache, the loop's early-started child."""

from __future__ import annotations

import numpy as np
import pandas as pd

import flexlv.flight.precompile as precompile
from flexlv.flight.precompile import LoopCompiler, cache_is_cold, compile_flight
from flexlv.flight.simulate import SimulationOptions, flight_records
from flexlv.interop.csvfile import write_float_csv


def test_float_csv_is_pandas_byte_for_byte(tmp_path):
    rng = np.random.default_rng(7)
    a = rng.standard_normal((300, 6)) * 10.0 ** rng.integers(-300, 300, (300, 6))
    a[3, 2] = np.nan
    a[4, :] = np.nan
    a[5, 0], a[5, 1], a[5, 2], a[5, 3], a[5, 4] = np.inf, -np.inf, -0.0, 5e-324, 1e308
    a[6, :] = np.round(a[6, :])
    df = pd.DataFrame(a, columns=[f"c{i}_m" for i in range(6)])
    for frame in (df, df.iloc[:0], df.iloc[:1]):
        frame.to_csv(tmp_path / "pandas.csv", index=False, float_format="%.9g")
        write_float_csv(frame, tmp_path / "fast.csv")
        assert (tmp_path / "fast.csv").read_bytes() == (tmp_path / "pandas.csv").read_bytes()
    mixed = df.assign(n=np.arange(300), s="a,b")  # not all float: pandas writes it
    mixed.to_csv(tmp_path / "pandas.csv", index=False, float_format="%.9g")
    write_float_csv(mixed, tmp_path / "fast.csv")
    assert (tmp_path / "fast.csv").read_bytes() == (tmp_path / "pandas.csv").read_bytes()


def test_compile_flight_on_a_warm_cache_flies_nothing_twice():
    records = flight_records("titan2", SimulationOptions(rigid=True, t_final=0.05))
    compile_flight(*records)  # compiles (or loads) in this process: the cache is then warm
    assert not cache_is_cold()
    assert compile_flight(*records) < 1.0  # everything loaded: no second compile


def test_loop_compiler_child_takes_the_records_or_ends_without_them(monkeypatch):
    records = flight_records("titan2", SimulationOptions(rigid=True, t_final=0.05))
    compile_flight(*records)  # warm: the child below loads the loop, it compiles nothing
    assert LoopCompiler().proc is None  # a warm cache starts no child
    if not precompile._can_fork():
        return
    monkeypatch.setattr(precompile, "cache_is_cold", lambda: True)
    idle = LoopCompiler()  # the command ended before its flight: the child is told so
    assert idle.proc is not None
    proc = idle.proc
    idle.close()
    assert proc.exitcode == 0 and idle.proc is None
    loop = LoopCompiler()
    child = loop.take(*records)  # records through the pipe: the child flies one period
    child.join()
    assert child.exitcode == 0
    assert loop.take(*records) is None  # handed over once
