"""Peer timing: JSBSim's bundled J246 rocket flown from lift-off preparations to t = 165 s.

flexlv's ascent benchmark times a 165-s launch-vehicle ascent simulation. As an external
reference point ("peer") this module times the same span of simulated flight in JSBSim, a
mature C++ flight-dynamics engine, using the Jupiter 246 launch vehicle and its script
``scripts/J2461.xml`` that ship inside the PyPI ``jsbsim`` package's data directory.

What is timed
-------------
For each run a fresh :class:`jsbsim.FGFDMExec` is created, the J2461 script is loaded and
``run_ic()`` is called; none of that set-up is timed. Only the stepping loop -- repeated
``FGFDMExec.run()`` calls from the initial condition until ``get_sim_time() >= t_final_s`` --
is measured with :func:`time.perf_counter`. One untimed warm-up run precedes the timed runs.

The script fixes the integration step at ``dt = 1/120 s`` (120 Hz; checked at run time through
``get_delta_t()``) and ends at 420 s, so 165 s is reached without touching the script.
JSBSim's console output (the script's ``<notify>`` messages every 10 s) is silenced so that
terminal I/O is not part of the measurement.
"""

from __future__ import annotations

import contextlib
import json
import os
import statistics
import sys
import time
from collections.abc import Iterator
from typing import Any

import jsbsim

SCRIPT_RELPATH = "scripts/J2461.xml"
"""Path of the J246 script relative to JSBSim's default root (data) directory."""


@contextlib.contextmanager
def _quiet_jsbsim() -> Iterator[None]:
    """Silence JSBSim console output for the duration of the context.

    JSBSim >= 1.3 routes its messages through a per-thread logger, which is replaced here by
    one that only passes fatal messages and restored afterwards. Older versions write straight
    to the C++ ``stdout``, so file descriptor 1 is redirected to ``os.devnull`` instead.

    Yields
    ------
    None
        Control returns to the caller's block with JSBSim output suppressed.
    """
    if hasattr(jsbsim, "set_logger") and hasattr(jsbsim, "DefaultLogger"):
        previous = jsbsim.get_logger()
        jsbsim.set_logger(jsbsim.DefaultLogger(jsbsim.LogLevel.FATAL))
        try:
            yield
        finally:
            jsbsim.set_logger(previous)
        return
    sys.stdout.flush()
    saved_fd = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved_fd, 1)
        os.close(devnull)
        os.close(saved_fd)


def _make_fdm() -> Any:
    """Create an executive, load the J2461 script and initialise it (untimed set-up).

    Returns
    -------
    jsbsim.FGFDMExec
        Executive positioned at the script's initial condition.

    Raises
    ------
    RuntimeError
        If the script cannot be loaded or the initial condition cannot be applied.
    """
    fdm = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
    fdm.set_debug_level(0)
    if not fdm.load_script(SCRIPT_RELPATH):
        raise RuntimeError(f"JSBSim could not load {SCRIPT_RELPATH}")
    if not fdm.run_ic():
        raise RuntimeError("JSBSim run_ic() failed for the J2461 script")
    return fdm


def _step_until(fdm: Any, t_final_s: float) -> float:
    """Step ``fdm`` with ``run()`` until ``t_final_s`` is reached or the script ends.

    Parameters
    ----------
    fdm : jsbsim.FGFDMExec
        Initialised executive.
    t_final_s : float
        Simulation time [s] at which to stop.

    Returns
    -------
    float
        Simulation time [s] actually reached.
    """
    while fdm.get_sim_time() < t_final_s:
        if not fdm.run():
            break
    return float(fdm.get_sim_time())


def time_jsbsim_j246(t_final_s: float = 165.0, repeats: int = 5) -> dict:
    """Time JSBSim stepping the J246 rocket from its initial condition to ``t_final_s``.

    Parameters
    ----------
    t_final_s : float, optional
        Simulation time [s] to step to. Default 165 s, the span of flexlv's ascent benchmark.
    repeats : int, optional
        Number of timed runs, after one untimed warm-up run. Default 5.

    Returns
    -------
    dict
        ``median_s`` (float): median wall time [s] of the timed stepping loops;
        ``runs_s`` (list of float): wall time [s] of each timed run;
        ``dt_s`` (float): integration step [s] reported by ``get_delta_t()``;
        ``sim_time_reached_s`` (float): simulation time [s] reached in the last run (less than
        ``t_final_s`` only if the script ended first);
        ``jsbsim_version`` (str): version of the installed ``jsbsim`` package.

    Raises
    ------
    ValueError
        If ``repeats`` is smaller than 1.
    """
    if repeats < 1:
        raise ValueError("repeats must be >= 1")
    runs_s: list[float] = []
    dt_s = float("nan")
    reached = float("nan")
    with _quiet_jsbsim():
        _step_until(_make_fdm(), t_final_s)  # warm-up: page in data, caches, allocator
        for _ in range(repeats):
            fdm = _make_fdm()
            dt_s = float(fdm.get_delta_t())
            t0 = time.perf_counter()
            reached = _step_until(fdm, t_final_s)
            runs_s.append(time.perf_counter() - t0)
            del fdm
    return {
        "median_s": statistics.median(runs_s),
        "runs_s": runs_s,
        "dt_s": dt_s,
        "sim_time_reached_s": reached,
        "jsbsim_version": str(jsbsim.__version__),
    }


if __name__ == "__main__":
    print(json.dumps(time_jsbsim_j246(), indent=2))
