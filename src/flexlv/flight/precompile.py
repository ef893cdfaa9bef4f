"""The first run's compile on both cores (docs/decisions.md #89).

numba compiles the core on first use and keeps the machine code in its on-disk cache
(``cache=True``: ``__pycache__`` beside the sources, or ``NUMBA_CACHE_DIR``). When that
cache is cold, :func:`compile_flight` compiles what a flight needs on two processes that
share the cache. A forked child compiles the flight loop
(:func:`flexlv.core.engine.fly_kernel` with the plant step: the longest chain, each
compiled after what it calls). This process meanwhile compiles first the functions the
child's loop reaches first (the burn clock, the modal tables, the scheduled filter's
law: docs/decisions.md #99), then the helpers that the child's plant step reaches last
(the slosh solve, the propulsion loads...), so that the child loads both from the cache,
then the functions around the flight (initial attitude, verdict, outputs), loading the
helpers the child has written; then it loads the loop. A command that creates a
:class:`LoopCompiler` first thing has the child forked before the vehicle is prepared:
the child then compiles the first helpers (they take no record) while this process
prepares the vehicle, and waits for the records.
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
import pickle
import sys
import threading
import time
from collections.abc import Callable

import numpy as np
from numba import typeof, types

from flexlv.core import dynamics as dyn
from flexlv.core import engine, outputs
from flexlv.core.flight_computer import (
    flight_computer_state_size,
    guidance_quaternion,
    scheduled_law_into,
)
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


def _waiting_child(conn) -> None:  # noqa: ANN001
    code = 1
    try:
        # while the parent prepares the vehicle: the loop's first helpers, whose types
        # need no record (and with them numba's own start-up, its typing and target
        # registries: about 0.6 s of CPU on a process's first compile); then the loop,
        # on the records the parent sends
        _compile_record_free_helpers()
        job = pickle.loads(conn.recv_bytes())
        if job is not None:  # None: the command ended before its flight
            _compile_loop(*job)
        code = 0
    except BaseException:  # noqa: BLE001 - the parent compiles what is missing
        code = 1
    os._exit(code)  # no interpreter teardown in a forked child


def _can_fork() -> bool:
    return (os.cpu_count() or 1) > 1 and sys.platform != "win32"


class LoopCompiler:
    """The cold compile's child started before the flight's records exist (a command
    creates it first thing, :func:`compile_flight` hands it the records): numba's own
    start-up is paid on the other core while this process prepares the vehicle
    (docs/decisions.md #99). Nothing is started when numba's cache is warm, on one core
    or without fork; :meth:`close` ends a child that got no records."""

    def __init__(self) -> None:
        self.proc = self.conn = None
        if not (_can_fork() and cache_is_cold()):
            return
        try:
            ctx = multiprocessing.get_context("fork")
            recv, self.conn = ctx.Pipe(duplex=False)
            self.proc = ctx.Process(target=_waiting_child, args=(recv,), daemon=True)
            self.proc.start()
        except (OSError, ValueError):
            self.proc = self.conn = None

    def take(self, p, fcp, s):  # noqa: ANN201
        """Send the flight's records to the child; returns the child process, or None
        (none started, or the records do not pickle: the caller compiles the loop).

        Parameters
        ----------
        p : VehicleParams
            Plant record.
        fcp : FlightComputerParams
            Flight-computer record.
        s : SimulationSettings
            Settings of the flight.
        """
        proc, self.proc = self.proc, None
        if proc is None:
            return None
        try:
            data = pickle.dumps((p, fcp, s), protocol=pickle.HIGHEST_PROTOCOL)
        except Exception:  # noqa: BLE001 - records that do not pickle: compiled here
            proc.terminate()
            proc.join()
            return None
        # sent from a thread: the 2.6 MB wait in the pipe until the child has finished
        # numba's start-up, and this process goes on meanwhile
        threading.Thread(target=self._send, args=(data,), daemon=True).start()
        return proc

    def _send(self, data: bytes) -> None:
        try:
            self.conn.send_bytes(data)
        except (OSError, ValueError):
            pass  # the child is gone: the caller's join returns, it compiles the loop

    def close(self) -> None:
        """End a child that got no records (the command ended before its flight)."""
        if self.proc is not None:
            try:
                self.conn.send_bytes(pickle.dumps(None))
            except (OSError, ValueError):
                self.proc.terminate()
            self.proc.join()
            self.proc = None


def _compile(disp, *args) -> None:
    """Compile ``disp`` for the types of ``args`` (numba's ``typeof``), without running it."""
    disp.compile(tuple(typeof(a) for a in args))


def _compile_record_free_helpers() -> None:
    """Compile the first functions the child's flight loop reaches (the burn clock, the
    fuel fraction, the modal tables: numba's compile events of a cold flight), with the
    argument types of their calls in the loop, and the verdict's pass over the states
    (:func:`flexlv.core.outputs.limit_flags`, about 1 s at load 2.5, which the parent
    would otherwise compile after the loop's child is done: docs/decisions.md #99);
    none of them takes a record, so this can run before the vehicle is prepared."""
    f64, i64 = types.float64, types.int64
    table2, table3 = types.float64[:, ::1], types.float64[:, :, ::1]  # C-contiguous
    dyn.burn_clock.compile((f64, table2))
    dyn.fuel_fraction.compile((f64, f64, f64, f64))
    for j in range(3):  # one specialisation per literal column index of the calls
        dyn.modal_value.compile((table3, i64, f64, i64, types.literal(j)))
    outputs.limit_flags.compile((table2, i64, i64, i64, f64, f64))  # as _compile_around


def _compile_early_helpers(fcp) -> None:
    """Compile the scheduled filter's law, which the child's flight loop reaches before
    its plant step (about 1 s at idle, compiled for every flight as the slosh solve is),
    with the argument types of its call in
    :func:`flexlv.core.flight_computer.flight_computer_step_into`: the child loads it
    from the cache when it gets there. A type that drifts costs time (the child compiles
    its own), never a result."""
    if fcp.n_filter_knots == 0:  # a fixed filter's loop does not compile it (#102)
        return
    a1, f, i = np.zeros(1), 0.0, 0
    _compile(scheduled_law_into, a1, a1, f, a1, a1, a1, i, f, i, fcp)


def _compile_plant_early_helpers(p) -> None:
    """Compile the helpers the child's plant step reaches first (the modal frequencies,
    the mass properties, the air data, the aerodynamic loads, the thrust: numba's compile
    events of a cold flight, about 2.5 s at load 4), with the argument types of their
    calls in :func:`flexlv.core.dynamics.derivatives_into` and the plant step: the child
    reaches them some seconds after it gets the records (the loop's own translation
    first) and then loads them from the cache. Worth it since #102 took the slosh solve
    off this process's share (docs/decisions.md #99)."""
    f, i = 0.0, 0
    _compile(dyn.modal_frequency, p.mode_omega, i, f, i)
    _compile(dyn.mass_properties, f, f, p.fuel_nodes, p.mass_nodes, p.xcg_nodes,
             p.inertia_nodes)
    _compile(dyn.air_data_t, np.zeros(1), (f,) * 9, p.wind_alt, p.wind_ned)
    _compile(dyn.aerodynamic_loads, f, f, f, f, f, f, f, f, f, p.ref_area, p.ref_length,
             p.roll_ref_length, p.aero_alpha, p.aero_mach, p.aero_ca, p.aero_cn,
             p.aero_xcp, p.cmq, p.cnr, p.clp)
    _compile(dyn.vehicle_thrust, f, f, f, p)


def _compile_late_helpers(p) -> None:
    """Compile the helpers the child's plant step reaches last, with the argument types of
    their calls in :func:`flexlv.core.dynamics.derivatives_into`: the child then loads them
    from the cache. Types that drift from those calls cost time (the child compiles its
    own), never a result."""
    a1, f, i, v3 = np.zeros(1), 0.0, 0, (0.0, 0.0, 0.0)
    # the paper's equations only: the loop is compiled without the couplings (#102)
    if engine.couplings_argument(p, a1) is not None:
        _compile(dyn.slosh_coupled_accelerations, a1, i, i, f, v3, v3, f, v3, v3, v3, f, f,
                 p, np.zeros((1, 1)))
        _compile(dyn.jet_damping_moment, v3, f, p.engine_cos_lambda, p.engine_sin_lambda,
                 p.engine_radius, p.gimbal_station, f)
        _compile(dyn.mass_flow_rate, f, f, p.fuel_nodes, p.mass_nodes)
        _compile(dyn.tail_wags_dog_loads, a1, p.engine_cos_lambda, p.engine_sin_lambda,
                 p.engine_radius, p.gimbal_station, f, p.engine_moving_mass,
                 p.engine_cg_offset, p.engine_inertia)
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


def compile_flight(p, fcp, s, meanwhile: Callable[[], object] | None = None,
                   loop: LoopCompiler | None = None) -> float:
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
    loop : LoopCompiler, optional
        A child started earlier by the command: it compiles the flight loop on these
        records (otherwise one is forked now when the cache is cold).
    """
    start = time.perf_counter()
    child = loop.take(p, fcp, s) if loop is not None else None
    early = child is not None  # that child has compiled the record-free helpers
    if child is None and cache_is_cold() and _can_fork():
        try:
            child = multiprocessing.get_context("fork").Process(
                target=_child, args=(p, fcp, s), daemon=True)
            child.start()
        except (OSError, ValueError):
            child = None
    if child is not None:  # before the child's loop reaches them
        if not early:
            _compile_record_free_helpers()
        _compile_early_helpers(fcp)
        _compile_plant_early_helpers(p)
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
    loop = LoopCompiler()  # a cold cache: the loop's child starts while the records are built
    try:
        seconds = compile_flight(*flight_records("falcon9", SimulationOptions()), loop=loop)
    finally:
        loop.close()
    total = time.perf_counter() - start
    state = "compiled" if seconds > 2.0 else "loaded from numba's cache"
    print(f"flexlv's flight core {state} in {seconds:.1f} s ({total:.1f} s with the imports)")


if __name__ == "__main__":
    main()
