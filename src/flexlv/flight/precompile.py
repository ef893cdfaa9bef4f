"""The first run's compile in two processes (docs/decisions.md #89).

numba compiles the core on first use and keeps the machine code in its on-disk cache
(``cache=True``: ``__pycache__`` beside the sources, or ``NUMBA_CACHE_DIR``). When that
cache is cold, :func:`compile_flight` compiles what a flight needs on both cores at once:
a forked child compiles the plant step (:func:`flexlv.core.engine.plant_step_into`, the
largest piece) into the cache while this process compiles the post-flight functions
(outputs, verdict); then this process compiles the flight loop, which loads the plant step
from the cache. Every function is compiled with the same types and flags as in the flight
itself (the plant step is ``_nrt=False`` by its own decorator, whoever compiles it), so
the machine code, and every flight, is the same as one process would make.

``python -m flexlv.flight.precompile`` fills the cache for the bundled Falcon 9 (one
specialisation serves every vehicle record) and prints how long it took: the setup step of
``make run``.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import time

import numpy as np

from flexlv.core import engine, outputs
from flexlv.core.dynamics import derivative_scratch
from flexlv.core.params import IX_GIMBAL


def cache_is_cold() -> bool:
    """Whether numba's on-disk cache holds no entry yet for the flight loop or the plant
    step (numba's index files; a cache written for other argument types counts as warm)."""
    for disp in (engine.fly_kernel, engine.plant_step_into):
        cache = getattr(disp, "_cache", None)
        index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
        if index is None:  # not a caching dispatcher, or numba's layout changed
            return False
        if not os.path.exists(index):
            return True
    return False


def _compile_plant_step(p, s, x0: np.ndarray, u: np.ndarray, h: float) -> None:
    """Compile (or load) the plant step with the flight loop's argument types."""
    n = x0.shape[0]
    engine.plant_step_into(np.empty(n), np.empty((5, n)), engine.modal_scratch.py_func(p),
                           derivative_scratch.py_func(p), 0.0, x0.copy(), u, h, p,
                           s.integrator == engine.INTEGRATOR_EXPONENTIAL)


def _child(p, s, x0: np.ndarray, u: np.ndarray, h: float) -> None:
    code = 0
    try:
        _compile_plant_step(p, s, x0, u, h)
    except BaseException:  # noqa: BLE001 - the parent compiles it itself then
        code = 1
    os._exit(code)  # no interpreter teardown in a forked child


def _compile_post_flight(p, fcp, x0: np.ndarray) -> None:
    """Compile the functions a flight calls after the loop, on a two-sample log."""
    from flexlv.flight.simulate import effectiveness  # noqa: PLC0415 - circular

    times = np.zeros(2)
    states = np.ascontiguousarray(np.tile(x0, (2, 1)))
    outputs.flight_outputs(times, states, p, fcp, effectiveness(p))
    n_ax = 2 * p.engine_lambda.shape[0]
    outputs.limit_flags(states, IX_GIMBAL + n_ax, IX_GIMBAL, n_ax, 1.0, 1.0)
    if p.n_modes > 0:
        outputs.fuel_fractions(times, p)


def compile_flight(p, fcp, s, x0: np.ndarray, z0: np.ndarray) -> float:
    """Compile (or load from numba's cache) everything a flight of these records runs;
    with a cold cache, on two processes at once. Returns the seconds it took.

    Parameters
    ----------
    p, fcp, s, x0, z0
        The records, settings and initial states of :func:`flexlv.core.engine.run_flight`.
    """
    start = time.perf_counter()
    u = np.zeros(fcp.allocation.shape[0])
    h = fcp.dt / s.substeps
    child = None
    if cache_is_cold() and (os.cpu_count() or 1) > 1 and sys.platform != "win32":
        try:
            child = multiprocessing.get_context("fork").Process(
                target=_child, args=(p, s, x0, u, h), daemon=True)
            child.start()
        except (OSError, ValueError):
            child = None
    _compile_post_flight(p, fcp, x0)
    if child is not None:
        child.join()
    # the loop (the plant step from the cache the child filled, or compiled here)
    engine.run_flight(x0, z0, p, fcp, s._replace(t_final=fcp.dt))
    return time.perf_counter() - start


def main() -> None:
    """Fill numba's cache for a default flight and say how long it took."""
    start = time.perf_counter()
    from flexlv.flight.simulate import SimulationOptions, flight_records  # noqa: PLC0415

    p, fcp, s, x0, z0 = flight_records("falcon9", SimulationOptions())
    seconds = compile_flight(p, fcp, s, x0, z0)
    total = time.perf_counter() - start
    state = "compiled" if seconds > 2.0 else "loaded from numba's cache"
    print(f"flexlv's flight core {state} in {seconds:.1f} s ({total:.1f} s with the imports)")


if __name__ == "__main__":
    main()
