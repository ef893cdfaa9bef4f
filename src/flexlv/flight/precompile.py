"""The first run's compile on both cores (docs/decisions.md #89).

numba compiles the core on first use and keeps the machine code in its on-disk cache
(``cache=True``: ``__pycache__`` beside the sources, or ``NUMBA_CACHE_DIR``). When that
cache is cold, :func:`compile_flight` compiles what a flight needs on two processes that
share the cache. A forked child compiles the flight loop
(:func:`flexlv.core.engine.fly_kernel` with the plant step: the longest chain, each
compiled after what it calls). This process meanwhile compiles the helpers that the
child's plant step reaches last (the slosh solve, the propulsion loads...), so that the
child loads them from the cache, then the functions around the flight (initial attitude,
verdict, outputs), loading the helpers the child has written; then it loads the loop.
Each function is compiled with the types and flags of the flight itself (the plant step,
the slosh solve and the helpers are ``_nrt=False`` by their own decorators, whoever
compiles them first), so the machine code, and every flight, is the one a single process
makes.

``python -m flexlv.flight.precompile`` fills the cache for the bundled Falcon 9 (one
specialisation serves every vehicle record) and prints how long it took: the setup step of
``make run``.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import time
from collections.abc import Callable

import numpy as np
from numba import typeof

from flexlv.core import dynamics as dyn
from flexlv.core import engine, outputs
from flexlv.core.flight_computer import flight_computer_state_size, guidance_quaternion
from flexlv.core.params import IX_GIMBAL, IX_QUAT, state_size
from flexlv.flight.simulate import SimulationOptions, effectiveness, flight_records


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


def _initial_states(p, fcp) -> tuple[np.ndarray, np.ndarray]:
    """States of the flight's shapes (level attitude; values of no matter: one step)."""
    x0 = np.zeros(state_size(p.engine_lambda.shape[0], p.n_modes, p.n_slosh))
    x0[IX_QUAT] = 1.0
    return x0, np.zeros(flight_computer_state_size(fcp))


def _compile_loop(p, fcp, s) -> None:
    """Compile (or load) the flight loop: one flight-computer period flown."""
    x0, z0 = _initial_states(p, fcp)
    engine.run_flight(x0, z0, p, fcp, s._replace(t_final=fcp.dt))


def _child(p, fcp, s) -> None:
    code = 0
    try:
        _compile_loop(p, fcp, s)
    except BaseException:  # noqa: BLE001 - the parent compiles what is missing
        code = 1
    os._exit(code)  # no interpreter teardown in a forked child


def _compile(disp, *args) -> None:
    """Compile ``disp`` for the types of ``args`` (numba's ``typeof``), without running it."""
    disp.compile(tuple(typeof(a) for a in args))


def _compile_late_helpers(p) -> None:
    """Compile the helpers the child's plant step reaches last, with the argument types of
    their calls in :func:`flexlv.core.dynamics.derivatives_into`: the child then loads them
    from the cache. Types that drift from those calls cost time (the child compiles its
    own), never a result."""
    a1, f, i, v3 = np.zeros(1), 0.0, 0, (0.0, 0.0, 0.0)
    _compile(dyn.slosh_coupled_accelerations, a1, i, i, f, v3, v3, f, v3, v3, v3, f, f, p,
             np.zeros((1, 1)))
    _compile(dyn.jet_damping_moment, v3, f, p.engine_cos_lambda, p.engine_sin_lambda,
             p.engine_radius, p.gimbal_station, f)
    _compile(dyn.mass_flow_rate, f, f, p.fuel_nodes, p.mass_nodes)
    _compile(dyn.tail_wags_dog_loads, a1, p.engine_cos_lambda, p.engine_sin_lambda,
             p.engine_radius, p.gimbal_station, f, p.engine_moving_mass, p.engine_cg_offset,
             p.engine_inertia)
    _compile(dyn.actuator_derivatives, f, f, f, p.act_wn, p.act_zeta, p.act_rate_limit,
             p.act_pos_limit)
    _compile(dyn.propulsion_loads, a1, a1, a1, f, f, p.engine_cos_lambda,
             p.engine_sin_lambda, p.engine_radius, p.gimbal_station, p.phi_nozzle,
             p.sigma_nozzle, i, f, f, p.engine_schedule_on, p.engine_schedule)
    _compile(dyn.gimbal_cos_sin_into, a1, p.gimbal_offset, a1, a1)


def _compile_around(p, fcp) -> None:
    """Compile the functions a flight calls besides the loop, on a two-sample log."""
    guidance_quaternion(0.0, fcp)
    x0, _ = _initial_states(p, fcp)
    times = np.zeros(2)
    states = np.ascontiguousarray(np.tile(x0, (2, 1)))
    n_ax = 2 * p.engine_lambda.shape[0]
    outputs.limit_flags(states, IX_GIMBAL + n_ax, IX_GIMBAL, n_ax, 1.0, 1.0)
    if p.n_modes > 0:
        outputs.fuel_fractions(times, p)
    outputs.flight_outputs(times, states, p, fcp, effectiveness(p))


def compile_flight(p, fcp, s, meanwhile: Callable[[], object] | None = None) -> float:
    """Compile (or load from numba's cache) everything a flight of these records runs;
    with a cold cache, on two processes at once. Returns the seconds it took.

    Parameters
    ----------
    p : VehicleParams
        Plant record.
    fcp : FlightComputerParams
        Flight-computer record.
    s : SimulationSettings
        Settings of the flight (:func:`flexlv.flight.simulate.simulation_settings`).
    meanwhile : callable, optional
        Called once this process has compiled its share, while the child may still be
        compiling (the command's own imports: plots, netCDF), or at once when the cache
        is warm.
    """
    start = time.perf_counter()
    child = None
    if cache_is_cold() and (os.cpu_count() or 1) > 1 and sys.platform != "win32":
        try:
            child = multiprocessing.get_context("fork").Process(
                target=_child, args=(p, fcp, s), daemon=True)
            child.start()
        except (OSError, ValueError):
            child = None
    if child is not None:
        _compile_late_helpers(p)  # before the child's plant step reaches them
    _compile_around(p, fcp)
    if meanwhile is not None:
        meanwhile()
    if child is not None:
        child.join()
    _compile_loop(p, fcp, s)  # loaded from the cache the child filled (or compiled here)
    return time.perf_counter() - start


def main() -> None:
    """Fill numba's cache for a default flight and say how long it took."""
    start = time.perf_counter()
    seconds = compile_flight(*flight_records("falcon9", SimulationOptions()))
    total = time.perf_counter() - start
    state = "compiled" if seconds > 2.0 else "loaded from numba's cache"
    print(f"flexlv's flight core {state} in {seconds:.1f} s ({total:.1f} s with the imports)")


if __name__ == "__main__":
    main()
