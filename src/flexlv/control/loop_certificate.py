"""The LTV certificate of a vehicle's attitude loop along its flight (issue 34): the
closed loop at every linearisation time as a piecewise-linear time-varying system
(:func:`loop_ltv`), its windows certified (:func:`flexlv.control.ltv_certificate.
certify_window`), and the certified gain change beside the frozen-time gain margins of the
same loop (:func:`certified_gain_bound`); :func:`certify_loop` is the entry point
(docs/theory.md, "LTV certificate").
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from flexlv.control.loops import (
    LoopElements,
    closed_loop,
    pade_loop_elements,
    vehicle_pitch_controller,
)
from flexlv.control.ltv_certificate import (
    LTVCertificate,
    PiecewiseLTV,
    WindowPool,
    certify_in_pool,
    proves_window,
    windows_hold,
)
from flexlv.control.stability import NEUTRAL_GROWTH_RATE_PER_S
from flexlv.linear.linearize import TrajectoryLinearization, linearize_trajectory
from flexlv.model.filters import BendingFilter
from flexlv.model.prepared import Vehicle, as_vehicle
from flexlv.validation import checked_arguments

__all__ = ["LOOPS", "loop_ltv", "GainFamily", "gain_family", "GainBound",
           "certified_gain_bound", "flight_windows", "LoopCertificate", "certify_loop"]

#: The loops a certificate is made for: the flight loop's continuous check (servo and the
#: hold's half-period delay as a first-order Pade, :func:`flexlv.control.loops.
#: pade_loop_elements`) or the paper's convention (gimbal following the command).
LOOPS = ("continuous", "paper")


def loop_ltv(vehicle, bending_filter, linearization, *, axis: str = "pitch",  # noqa: ANN001
             loop: str = "continuous", gain_factor: float = 1.0,
             span_s: tuple[float, float] | None = None) -> PiecewiseLTV:
    """The closed attitude loop of a vehicle along its trajectory as a piecewise-linear
    time-varying system: the closed-loop state matrix at each linearisation time
    (:func:`flexlv.control.loops.closed_loop`, the vehicle's scheduled gains there), linear
    between them.

    Parameters
    ----------
    vehicle : Vehicle
        The prepared vehicle.
    bending_filter : BendingFilter or str
        The filter (or one of the vehicle's filters by name).
    linearization : TrajectoryLinearization
        The frozen-time models (their times are the pieces' ends).
    axis : {"pitch", "yaw"}, optional
        The channel (default pitch).
    loop : {"continuous", "paper"}, optional
        :data:`LOOPS` (default the flight loop's continuous check).
    gain_factor : float, optional
        Factor on the actuator command (the gain uncertainty of the robust bound).
    span_s : tuple of float, optional
        Only the models within this span [s], and the ones just outside it (so that the
        span's ends lie between models).
    """
    times = np.asarray(linearization.times, float)
    index = _span_indices(times, span_s)
    return PiecewiseLTV(times[index], np.stack(_loop_matrices(
        vehicle, bending_filter, linearization, axis, loop, gain_factor, index)))


def _span_indices(times: np.ndarray, span_s: tuple[float, float] | None) -> np.ndarray:
    """Indices of the models a span needs: those inside and one beyond each end."""
    if span_s is None:
        return np.arange(times.size)
    a, b = span_s
    first = max(0, int(np.searchsorted(times, a + 1e-9, side="right")) - 1)
    last = min(times.size - 1, int(np.searchsorted(times, b - 1e-9, side="left")))
    return np.arange(first, last + 1)


def _loop_matrices(vehicle, bending_filter, linearization, axis: str, loop: str,  # noqa: ANN001
                   gain_factor: float, index: np.ndarray) -> list[np.ndarray]:
    """The closed loop's state matrices [1/s] at the models ``index``."""
    if loop not in LOOPS:
        raise ValueError(f"loop must be one of {', '.join(LOOPS)}, got {loop!r}")
    if axis not in ("pitch", "yaw"):
        raise ValueError(f"axis must be pitch or yaw, got {axis!r}")
    bf = vehicle.filter(bending_filter) if isinstance(bending_filter, str) else bending_filter
    elements = pade_loop_elements(vehicle.file) if loop == "continuous" else LoopElements()
    models = linearization.pitch if axis == "pitch" else linearization.yaw
    mats = []
    for i in index:
        t = float(linearization.times[i])
        ctrl = vehicle_pitch_controller(vehicle.file, bf, t)
        if gain_factor != 1.0:
            ctrl = replace(ctrl, k_att=ctrl.k_att * gain_factor,
                           k_rate=ctrl.k_rate * gain_factor)
        mats.append(np.asarray(closed_loop(models[i], ctrl, elements).A, float))
    return mats


@dataclass(frozen=True)
class GainFamily:
    """The closed loop along the flight with a factor ``k`` on the actuator command:
    ``A(t, k) = A_0(t) + k A_1(t)`` (the loop's state matrix is affine in the factor: the
    controller's output enters the actuator linearly and nothing feeds through back).

    Attributes
    ----------
    times_s : numpy.ndarray
        Model times [s].
    A_open : numpy.ndarray
        ``A_0``: the loop's state matrices with the command cut (k = 0) [1/s].
    A_gain : numpy.ndarray
        ``A_1``: their change per unit of ``k`` [1/s].
    """

    times_s: np.ndarray
    A_open: np.ndarray
    A_gain: np.ndarray

    def at(self, factor: float) -> PiecewiseLTV:
        """The piecewise-linear loop with a factor on the command.

        Parameters
        ----------
        factor : float
            Factor on the actuator command [-] (1: the loop as designed).
        """
        return PiecewiseLTV(self.times_s, self.A_open + float(factor) * self.A_gain)

    def frozen_margins_db(self, *, top_db: float = 40.0, step_db: float = 0.25
                          ) -> tuple[np.ndarray, np.ndarray]:
        """Per model time, the frozen-time gain margins of this loop [dB]: the smallest
        increase and the smallest reduction of the factor (from 1) at which a closed-loop
        eigenvalue's real part passes the neutral rate (scan at ``step_db``, then
        bisection to 0.001 dB; ``top_db`` where none is found within it). An unstable band
        narrower than the scan step would be missed: the rigid loop's margins are
        crossings of the whole low- or high-frequency gain, not narrow bands.

        Parameters
        ----------
        top_db : float, optional
            Largest change searched [dB].
        step_db : float, optional
            Scan step [dB].
        """
        nu = NEUTRAL_GROWTH_RATE_PER_S

        def unstable(db: np.ndarray, sign: float, idx: np.ndarray) -> np.ndarray:
            k = 10.0 ** (sign * db / 20.0)
            A = self.A_open[idx] + k[:, None, None] * self.A_gain[idx]
            return np.max(np.linalg.eigvals(A).real, axis=1) > nu

        out = []
        n = self.times_s.size
        for sign in (1.0, -1.0):
            margin = np.full(n, top_db)
            found = np.zeros(n, bool)
            for db in np.arange(step_db, top_db + 0.5 * step_db, step_db):
                idx = np.flatnonzero(~found)
                if idx.size == 0:
                    break
                hit = idx[unstable(np.full(idx.size, db), sign, idx)]
                margin[hit], found[hit] = db, True
            idx = np.flatnonzero(found)
            hi = margin[idx]
            lo = np.maximum(hi - step_db, 0.0)
            while idx.size and float(np.max(hi - lo)) > 1e-3:
                mid = 0.5 * (lo + hi)
                bad = unstable(mid, sign, idx)
                hi, lo = np.where(bad, mid, hi), np.where(bad, lo, mid)
            margin[idx] = hi
            out.append(margin)
        return out[0], out[1]


@dataclass(frozen=True)
class GainBound:
    """The certified gain change in one direction, beside the frozen-time margin.

    Attributes
    ----------
    direction : str
        ``"increase"`` or ``"reduction"``.
    certified_db : float or None
        Largest change of the actuator command's gain [dB] with which every window still
        holds (certified or neutral); None if the nominal loop does not hold.
    failed_db : float or None
        The smallest change tried at which a window does not (None if none failed).
    limiting_window_s : tuple of float or None
        The window that failed at ``failed_db``.
    frozen_db : float
        The frozen-time gain margin of the same loop over the same windows [dB].
    frozen_time_s : float
        Where it is set [s].
    evaluations : int
        Gain levels judged.
    solves : int
        LMI problems solved.
    wall_time_s : float
        Wall time of the search [s].
    """

    direction: str
    certified_db: float | None
    failed_db: float | None
    limiting_window_s: tuple | None
    frozen_db: float
    frozen_time_s: float
    evaluations: int
    solves: int
    wall_time_s: float

    def to_dict(self) -> dict:
        """A JSON-ready record."""
        return {"direction": self.direction, "certified_db": self.certified_db,
                "failed_db": self.failed_db,
                "limiting_window_s": (None if self.limiting_window_s is None
                                      else list(self.limiting_window_s)),
                "frozen_db": self.frozen_db, "frozen_time_s": self.frozen_time_s,
                "evaluations": self.evaluations, "solves": self.solves,
                "wall_time_s": self.wall_time_s}


#: Fewest windows a worker process is started for (its start costs about 2 s, some ten
#: window solves).
WINDOWS_PER_WORKER = 16
#: The critical windows a gain search starts from: this many of the lowest frozen margins;
#: the bound found on them is then checked on every window (a failing one joins them).
CRITICAL_WINDOWS = 8


def certified_gain_bound(family: GainFamily, certificate: LTVCertificate, direction: str,
                         *, tolerance_db: float = 0.1, pool: WindowPool | None = None,
                         frozen_margins_db: tuple[np.ndarray, np.ndarray] | None = None
                         ) -> GainBound:
    """The largest change of the actuator command's gain (one direction) for which every
    window of ``certificate`` still holds, by bisection in dB.

    The frozen-time margin bounds it from above (on a one-piece window a frozen-unstable end
    cannot be certified), so the bisection runs between 0 and the frozen margin. Each level
    is judged first on the critical windows (the :data:`CRITICAL_WINDOWS` lowest frozen
    margins, where the bound is set), each with the Lyapunov matrices of the last level it
    held at (checked: no solve when they still prove it); the bound found there is then
    checked on every window, and a window that fails joins the critical ones and the
    bisection goes on below. The result holds on every window.

    Parameters
    ----------
    family : GainFamily
        The loop with a gain factor.
    certificate : LTVCertificate
        The nominal certificate (its windows and Lyapunov matrices).
    direction : {"increase", "reduction"}
        Which way.
    tolerance_db : float, optional
        Width of the final bracket [dB].
    pool : WindowPool, optional
        Worker processes (default: this one).
    frozen_margins_db : tuple of numpy.ndarray, optional
        :meth:`GainFamily.frozen_margins_db` if already computed.
    """
    if direction not in ("increase", "reduction"):
        raise ValueError(f"direction must be increase or reduction, got {direction!r}")
    start = time.perf_counter()
    pool = pool or WindowPool(1)
    sign = 1.0 if direction == "increase" else -1.0
    windows = [(w.t0_s, w.t1_s) for w in certificate.windows]
    up, down = frozen_margins_db or family.frozen_margins_db()
    margins = up if sign > 0 else down
    ts = family.times_s

    def window_margin(a: float, b: float) -> float:
        inside = (ts >= a - 1e-9) & (ts <= b + 1e-9)
        return float(np.min(margins[inside])) if inside.any() else float(np.min(margins))

    frozen_per_window = np.array([window_margin(a, b) for a, b in windows])
    worst = int(np.argmin(frozen_per_window))
    frozen_db = float(frozen_per_window[worst])
    inside = (ts >= windows[worst][0] - 1e-9) & (ts <= windows[worst][1] + 1e-9)
    frozen_time = float(ts[inside][np.argmin(margins[inside])])
    proofs: dict[tuple, list | None] = {
        (w.t0_s, w.t1_s): (None if w.lyapunov_start is None
                           else [w.lyapunov_start, w.lyapunov_end])
        for w in certificate.windows}
    if not certificate.holds:
        return GainBound(direction, None, 0.0, None, frozen_db, frozen_time, 0, 0,
                         time.perf_counter() - start)
    order = list(np.argsort(frozen_per_window, kind="stable"))
    critical = [windows[i] for i in order[:CRITICAL_WINDOWS]]
    evaluations = solves = 0
    failed_at: tuple | None = None

    def judge(db: float, subset: list[tuple], stop_at_first: bool) -> tuple | None:
        """The first window of ``subset`` that does not hold at ``db`` (None: all hold)."""
        nonlocal evaluations, solves
        evaluations += 1
        ltv = family.at(10.0 ** (sign * db / 20.0))
        chunks = pool.split(subset)
        results = pool.map(windows_hold, [
            (ltv, c, [proofs.get(w) for w in c], stop_at_first) for c in chunks])
        first_bad = None
        for part in results:
            for a, b, ok, proof, n_solves in part:
                solves += n_solves
                if ok:
                    proofs[(a, b)] = proof
                elif first_bad is None or a < first_bad[0]:
                    first_bad = (a, b)
        return first_bad

    def reach(window: tuple, start_db: float, stop_db: float) -> float:
        """The largest level in ``[start_db, stop_db]`` the window's proof still proves
        (bisection on exact checks, no solve): a feasible point is seldom at the edge."""
        proof = proofs.get(window)
        if proof is None:
            return start_db
        lo_, hi_ = start_db, stop_db
        while hi_ - lo_ > 0.25 * tolerance_db:
            m = 0.5 * (lo_ + hi_)
            if proves_window(family.at(10.0 ** (sign * m / 20.0)).window(*window), proof):
                lo_ = m
            else:
                hi_ = m
        return lo_

    lo, hi = 0.0, frozen_db + tolerance_db
    while True:
        while hi - lo > tolerance_db:
            mid = 0.5 * (lo + hi)
            bad = judge(mid, critical, True)
            if bad is None:
                # every critical window holds at mid; their proofs may reach further
                lo = max(mid, min(reach(w, mid, hi) for w in critical))
            else:
                hi, failed_at = mid, bad
        if lo == 0.0:
            break
        # the bound on every window (ordered by frozen margin: a failure shows early)
        rest = [windows[i] for i in order if windows[i] not in critical]
        bad = judge(lo, rest, False)
        if bad is None:
            break
        critical.append(bad)
        hi, failed_at, lo = lo, bad, 0.0
    return GainBound(direction, float(lo), None if failed_at is None else float(hi),
                     failed_at, frozen_db, frozen_time, evaluations, solves,
                     time.perf_counter() - start)


def gain_family(vehicle, bending_filter, linearization, *, axis: str = "pitch",  # noqa: ANN001
                loop: str = "continuous", span_s: tuple[float, float] | None = None
                ) -> GainFamily:
    """The loop of :func:`loop_ltv` with a factor on the actuator command, as
    :class:`GainFamily`: built at the factors 0 and 1 and checked affine at 2 (on the
    first, middle and last model).

    Parameters
    ----------
    vehicle : Vehicle
        The prepared vehicle.
    bending_filter : BendingFilter or str
        The filter.
    linearization : TrajectoryLinearization
        The frozen-time models.
    axis : {"pitch", "yaw"}, optional
        The channel.
    loop : {"continuous", "paper"}, optional
        :data:`LOOPS`.
    span_s : tuple of float, optional
        Only the models this span needs (:func:`loop_ltv`).
    """
    times = np.asarray(linearization.times, float)
    index = _span_indices(times, span_s)
    zero, one = (np.stack(_loop_matrices(vehicle, bending_filter, linearization, axis, loop,
                                         k, index)) for k in (0.0, 1.0))
    family = GainFamily(times[index], zero, one - zero)
    probe = np.unique([0, index.size // 2, index.size - 1])
    two = np.stack(_loop_matrices(vehicle, bending_filter, linearization, axis, loop, 2.0,
                                  index[probe]))
    scale = float(np.max(np.abs(two))) or 1.0
    if float(np.max(np.abs(family.at(2.0).A[probe] - two))) > 1e-9 * scale:
        raise ValueError("the loop's state matrix is not affine in the command's gain")
    return family


def flight_windows(times_s: np.ndarray, t0: float | None = None, t1: float | None = None,
                   length_s: float | None = None) -> list[tuple[float, float]]:
    """Consecutive windows covering ``[t0, t1]`` (default: the models' span), each between
    model times: one piece each by default, or about ``length_s`` [s] long.

    Parameters
    ----------
    times_s : numpy.ndarray
        Model times [s].
    t0, t1 : float, optional
        The span [s].
    length_s : float, optional
        Window length [s] (default: one piece).
    """
    ts = np.asarray(times_s, float)
    a = ts[0] if t0 is None else float(t0)
    b = ts[-1] if t1 is None else float(t1)
    if not (ts[0] - 1e-9 <= a < b <= ts[-1] + 1e-9):
        raise ValueError(f"window {a:g}-{b:g} s must lie within the models' "
                         f"{ts[0]:g}-{ts[-1]:g} s")
    edges = np.concatenate([[a], ts[(ts > a + 1e-9) & (ts < b - 1e-9)], [b]])
    if length_s is not None and length_s > 0.0:
        keep = [edges[0]]
        for e in edges[1:-1]:
            if e - keep[-1] >= length_s - 1e-9:
                keep.append(e)
        if edges[-1] - keep[-1] < 0.5 * length_s and len(keep) > 1:
            keep.pop()
        edges = np.array([*keep, edges[-1]])
    return [(float(x), float(y)) for x, y in zip(edges[:-1], edges[1:], strict=True)]


@dataclass(frozen=True)
class LoopCertificate:
    """The time-varying certificate of one loop of a vehicle along its flight
    (:func:`certify_loop`).

    Attributes
    ----------
    vehicle, bending_filter, axis, loop : str
        What was certified.
    certificate : LTVCertificate
        Per window.
    gain : tuple of GainBound
        Increase and reduction (empty if not asked).
    times_s, frozen_increase_db, frozen_reduction_db : numpy.ndarray
        The frozen-time gain margins of the same loop at every model time [s], [dB].
    wall_time_s : float
        Everything [s] (loops, windows, the gain search).
    """

    vehicle: str
    bending_filter: str
    axis: str
    loop: str
    certificate: LTVCertificate
    gain: tuple[GainBound, ...] = ()
    times_s: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    frozen_increase_db: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    frozen_reduction_db: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    wall_time_s: float = 0.0

    @property
    def label(self) -> str:
        """Filter and axis."""
        return f"{self.bending_filter} {self.axis}"

    def line(self) -> str:
        """One line for the command line."""
        c = self.certificate.counts()
        ws = self.certificate.windows
        rates = [w.decay_rate_per_s for w in ws if np.isfinite(w.decay_rate_per_s)]
        text = (f"{self.label} ({self.loop} loop), {ws[0].t0_s:g}-{ws[-1].t1_s:g} s in "
                f"{len(ws)} windows: {c['certified']} certified, {c['neutral']} neutral, "
                f"{c['not certified']} not certified")
        if rates:
            text += f"; decay rate {min(rates):.2e} to {max(rates):.2e} 1/s"
        for g in self.gain:
            bound = "none" if g.certified_db is None else f"{g.certified_db:.2f} dB"
            text += (f"; gain {g.direction} certified {bound} (frozen-time "
                     f"{g.frozen_db:.2f} dB at {g.frozen_time_s:g} s)")
        return text + f"; {self.wall_time_s:.1f} s"

    def to_pandas(self):  # noqa: ANN201
        """One row per window."""
        return self.certificate.to_pandas()

    def summary(self) -> dict:
        """The verdicts and the gain bounds without the windows (what robustness.json and
        the report show beside the frozen-time and nonlinear figures)."""
        ws = self.certificate.windows
        rates = [w.decay_rate_per_s for w in ws if np.isfinite(w.decay_rate_per_s)]
        return {"bending_filter": self.bending_filter, "axis": self.axis, "loop": self.loop,
                "span_s": [ws[0].t0_s, ws[-1].t1_s], "windows": len(ws),
                "counts": self.certificate.counts(),
                "decay_rate_per_s": [min(rates), max(rates)] if rates else None,
                "chained_contraction": self.certificate.chained_contraction(),
                "gain": {g.direction: g.to_dict() for g in self.gain},
                "solve_time_s": self.certificate.solve_time_s,
                "wall_time_s": self.wall_time_s}

    def to_dict(self) -> dict:
        """``certificate.json`` content for this loop."""
        return {"vehicle": self.vehicle, "bending_filter": self.bending_filter,
                "axis": self.axis, "loop": self.loop,
                "gain": {g.direction: g.to_dict() for g in self.gain},
                "frozen_margins": {"times_s": self.times_s.tolist(),
                                   "increase_db": self.frozen_increase_db.tolist(),
                                   "reduction_db": self.frozen_reduction_db.tolist()},
                "wall_time_s": self.wall_time_s, **self.certificate.to_dict()}


@checked_arguments(minimum={"workers": 1})
def certify_loop(vehicle: Vehicle | str = "falcon9",
                 bending_filter: BendingFilter | str = "elliptic",
                 linearization: TrajectoryLinearization | None = None, *,
                 axis: str = "pitch", loop: str = "continuous",
                 window_s: tuple[float, float] | None = None,
                 window_length_s: float | None = None, gain_bound: bool = True,
                 tolerance_db: float = 0.1, workers: int = 1) -> LoopCertificate:
    """The LMI certificate of a vehicle's attitude loop along its trajectory, per window,
    and (with ``gain_bound``) the certified gain change in both directions beside the
    frozen-time gain margins of the same loop (one entry point).

    Parameters
    ----------
    vehicle : Vehicle or str
        The prepared vehicle (or a name or path, prepared once).
    bending_filter : BendingFilter or str
        The filter (a value or one of the vehicle's filter names).
    linearization : TrajectoryLinearization, optional
        The frozen-time models (default: made here).
    axis : {"pitch", "yaw"}, optional
        The channel.
    loop : {"continuous", "paper"}, optional
        :data:`LOOPS`.
    window_s : tuple of float, optional
        Span certified [s] (default the models' span).
    window_length_s : float, optional
        Window length [s] (default one piece: consecutive models).
    gain_bound : bool, optional
        Also search the certified gain bounds (default True).
    tolerance_db : float, optional
        Their bisection's width [dB].
    workers : int, optional
        Processes (default 1).
    """
    vehicle = as_vehicle(vehicle)
    if linearization is None:
        linearization = linearize_trajectory(vehicle)
    start = time.perf_counter()
    bf = vehicle.filter(bending_filter) if isinstance(bending_filter, str) else bending_filter
    family = gain_family(vehicle, bf, linearization, axis=axis, loop=loop, span_s=window_s)
    t0, t1 = (None, None) if window_s is None else window_s
    windows = flight_windows(family.times_s, t0, t1, window_length_s)
    ltv = family.at(1.0)
    label = f"{vehicle.name} {bf.name} {axis} ({loop} loop)"
    # a worker process costs about 2 s to start (it imports cvxpy): worth it for more
    # than WINDOWS_PER_WORKER windows each
    with WindowPool(min(workers, -(-len(windows) // WINDOWS_PER_WORKER))) as pool:
        cert = certify_in_pool(ltv, windows, pool, label=label)
        margins = family.frozen_margins_db()
        gains = (tuple(certified_gain_bound(family, cert, d, tolerance_db=tolerance_db,
                                            pool=pool, frozen_margins_db=margins)
                       for d in ("increase", "reduction"))
                 if gain_bound else ())
    return LoopCertificate(vehicle.name, bf.name, axis, loop, cert, gains, family.times_s,
                           margins[0], margins[1], time.perf_counter() - start)
