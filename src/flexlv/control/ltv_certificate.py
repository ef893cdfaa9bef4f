"""Stability of the time-varying loop: a Lyapunov certificate for a piecewise-linear-in-time
system, solved as linear matrix inequalities (issue 34; docs/theory.md, "LTV certificate").

The frozen-time verdicts of flexlv judge the loop at each second as if the vehicle stopped
changing; the eigenvalues of a time-varying system do not decide its stability (the
Vinograd / Markus-Yamabe examples). Here the closed loop is taken as what the frozen-time
models define between their times, ``A(t)`` linear between consecutive models
(:class:`PiecewiseLTV`), and stability is certified by a Lyapunov function ``V = x^T P(t)
x`` whose matrix is itself linear in time on each piece, continuous across pieces.

Conditions (derived in docs/theory.md, "LTV certificate", after the approach of Ahmed,
Khan and Riaz, arXiv 2309.13033): on a piece of length
``h`` with end matrices ``A_0, A_1`` and ``P_0, P_1``, write ``s = (t - t_k) / h`` and
``D = (P_1 - P_0) / h``. Then ``P' + A^T P + P A + 2 alpha P = (1-s)^2 M_00 + 2 s (1-s)
M_01 + s^2 M_11`` with

* ``M_00 = D + A_0^T P_0 + P_0 A_0 + 2 alpha P_0``,
* ``M_11 = D + A_1^T P_1 + P_1 A_1 + 2 alpha P_1``,
* ``M_01 = D + (A_0^T P_1 + P_1 A_0 + A_1^T P_0 + P_0 A_1) / 2 + alpha (P_0 + P_1)``,

and since ``(1-s)^2, 2 s (1-s), s^2`` are non-negative on ``[0, 1]``, ``M_00, M_01, M_11 <=
0`` with ``P_k >= I`` is sufficient for ``V' <= -2 alpha V`` on the whole piece, hence
``|x(t_1)| <= sqrt(lambda_max(P(t_0)) / lambda_min(P(t_1))) exp(-alpha (t_1 - t_0))
|x(t_0)|``; a window also asks ``P(t_1) >= P(t_0)`` (:class:`LyapunovLMIs`), so that a
certified window contracts the state in the fixed norm of ``P(t_0)``. For a fixed
``alpha`` these are LMIs (cvxpy, Clarabel); the largest feasible ``alpha`` is found by
bisection (feasibility is monotone in ``alpha``). ``alpha > 0``: certified, with that
decay rate; ``alpha <= 0``: not certified, the bound is a growth bound over the window.
The conditions are sufficient, not necessary: a loop that is not certified may still be
stable (conservatism: the Lyapunov matrix is linear on each piece, the quadratic-in-time
term is bounded by its Bernstein coefficients; finer knots reduce both).

Conditioning: the loop's states span frequencies from 1e-3 to 1e2 rad/s, so each window is
solved in coordinates balanced once for its middle matrix (a constant similarity leaves
the certificate unchanged), and ``P`` is reported back in the loop's own coordinates.

Why one long module: the solve, the exact check of its candidate, the window search and
the windows' feasibility question share the private balancing and proof check; split apart
they would import each other's private pieces. The worker pool (``WindowPool``) is the
piece to move out when the file grows again.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
from scipy.linalg import matrix_balance

from flexlv.control.stability import NEUTRAL_GROWTH_RATE_PER_S
from flexlv.errors import FlexlvInputError
from flexlv.validation import checked_arguments

__all__ = ["PiecewiseLTV", "LyapunovLMIs", "LMISolution", "LyapunovCheck", "verify_lyapunov",
           "VERDICTS", "window_verdict", "WindowCertificate", "LTVCertificate",
           "certify_window", "certify_windows", "certify_ltv", "certify_in_pool",
           "lyapunov_lmis_feasible",
           "WindowPool", "proves_window", "window_holds", "windows_hold"]

#: Solver of the LMIs (cvxpy's interface): Clarabel, an interior-point conic solver.
SOLVER = "CLARABEL"
#: Bisection on the decay rate stops at this width [1/s]: the order of flexlv's neutral
#: growth rate (ln 1.02 / 200 s = 9.9e-5 1/s, control.stability), below which a rate is
#: not told from zero anyway.
ALPHA_TOLERANCE_PER_S = 1e-4
#: Solver options: the certificate does not rest on the solver's accuracy (every candidate
#: is checked in double precision by :func:`verify_lyapunov`), so Clarabel stops at 1e-7
#: instead of its default 1e-8 (about 15 % fewer iterations on the Falcon 9 loop).
SOLVER_OPTIONS = {"CLARABEL": {"tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7}}


@dataclass(frozen=True)
class PiecewiseLTV:
    """``x' = A(t) x`` with ``A`` linear in time between the models at ``times_s``.

    Attributes
    ----------
    times_s : numpy.ndarray
        Strictly increasing model times [s], shape ``(n,)``.
    A : numpy.ndarray
        State matrices [1/s] at those times, shape ``(n, n_x, n_x)``.
    """

    times_s: np.ndarray
    A: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.times_s, float)
        A = np.asarray(self.A, float)
        if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0.0):
            raise ValueError("times_s must hold at least two strictly increasing times")
        if A.ndim != 3 or A.shape[0] != t.size or A.shape[1] != A.shape[2]:
            raise ValueError(f"A must have shape (n, n_x, n_x) with n = {t.size}, got "
                             f"{A.shape}")
        if not np.all(np.isfinite(A)):
            raise ValueError("A must be finite")
        object.__setattr__(self, "times_s", t)
        object.__setattr__(self, "A", A)

    @property
    def n_states(self) -> int:
        """Number of states."""
        return int(self.A.shape[1])

    def at(self, t: float) -> np.ndarray:
        """``A(t)`` [1/s]: linear between the models, held beyond the ends.

        Parameters
        ----------
        t : float
            Time [s].
        """
        ts = self.times_s
        k = int(np.clip(np.searchsorted(ts, t, side="right") - 1, 0, ts.size - 2))
        s = float(np.clip((t - ts[k]) / (ts[k + 1] - ts[k]), 0.0, 1.0))
        return (1.0 - s) * self.A[k] + s * self.A[k + 1]

    def window(self, t0: float, t1: float, knot_step_s: float | None = None) -> PiecewiseLTV:
        """The system on ``[t0, t1]``: its model times inside, the ends added, and knots
        every ``knot_step_s`` [s] if given (``A`` there by the same interpolation, so the
        system is unchanged; the Lyapunov matrix gets more freedom).

        Parameters
        ----------
        t0, t1 : float
            Window [s], ``t0 < t1`` within the models' span.
        knot_step_s : float, optional
            Largest distance between knots [s].
        """
        ts = self.times_s
        if not (ts[0] - 1e-9 <= t0 < t1 <= ts[-1] + 1e-9):
            raise ValueError(f"window {t0:g}-{t1:g} s must lie within {ts[0]:g}-{ts[-1]:g} s")
        inner = ts[(ts > t0 + 1e-9) & (ts < t1 - 1e-9)]
        knots = np.concatenate([[t0], inner, [t1]])
        if knot_step_s is not None:
            parts = [np.linspace(a, b, max(1, int(np.ceil((b - a) / knot_step_s - 1e-9))) + 1)
                     for a, b in zip(knots[:-1], knots[1:], strict=True)]
            knots = np.unique(np.concatenate(parts))
        return PiecewiseLTV(knots, np.stack([self.at(float(t)) for t in knots]))

    def transition(self, t0: float, t1: float, *, rtol: float = 1e-9) -> np.ndarray:
        """The state-transition matrix ``Phi(t1, t0)`` of the piecewise-linear system
        (``scipy.integrate.solve_ivp``, DOP853, piece by piece).

        Parameters
        ----------
        t0, t1 : float
            Start and end [s].
        rtol : float, optional
            Relative tolerance of the integration.
        """
        from scipy.integrate import solve_ivp

        n = self.n_states
        edges = np.concatenate([[t0], self.times_s[(self.times_s > t0) & (self.times_s < t1)],
                                [t1]])
        Phi = np.eye(n)
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            A0, A1 = self.at(a), self.at(b)

            def rhs(t, y, a=a, b=b, A0=A0, A1=A1):
                s = (t - a) / (b - a)
                return (((1.0 - s) * A0 + s * A1) @ y.reshape(n, n)).ravel()

            sol = solve_ivp(rhs, (a, b), Phi.ravel(), method="DOP853", rtol=rtol,
                            atol=1e-12)
            Phi = sol.y[:, -1].reshape(n, n)
        return Phi

    def frozen_growth_rates(self) -> np.ndarray:
        """Largest real part of the eigenvalues of each model [1/s] (the frozen-time
        verdict)."""
        return np.array([np.max(np.linalg.eigvals(a).real) for a in self.A])


class LMISolution(NamedTuple):
    """One solve of :class:`LyapunovLMIs`.

    Attributes
    ----------
    feasible : bool
        The solver found the conditions feasible (before the exact check).
    status : str
        The solver's status (or its error).
    P : list of numpy.ndarray or None
        The Lyapunov matrices at the knots (None if not feasible).
    solve_time_s : float
        Wall time of the solve [s].
    """

    feasible: bool
    status: str
    P: list | None
    solve_time_s: float


class LyapunovLMIs:
    """The piecewise-linear Lyapunov conditions of a window as one cvxpy problem with the
    decay rate a parameter: built (canonicalised) once, solved for each ``alpha`` of the
    bisection.

    Constraints: ``P_k >= I`` at every knot, ``P_end >= P_start`` (the window does not
    inflate the norm it is measured in, so a certified window contracts the state in the
    fixed norm of ``P_start``: ``|x(t1)|_P0 <= exp(-alpha T) |x(t0)|_P0``; without it a
    Lyapunov matrix that shrinks along the window would "certify" a growing state), and
    ``M_00, M_01, M_11 <= 0`` on every piece (module docstring). Objective: the smallest
    ``lambda_max(P_start)`` (a tight growth bound). What the solver returns is only a
    candidate: :func:`verify_lyapunov` checks it.

    Parameters
    ----------
    ltv : PiecewiseLTV
        The window's system (its times are the knots); best balanced already.
    solver : str, optional
        cvxpy solver name (default Clarabel).
    tight : bool, optional
        Minimise ``lambda_max(P_start)`` (default); False: any feasible point (a yes or
        no question, e.g. :func:`window_holds`).
    """

    def __init__(self, ltv: PiecewiseLTV, solver: str = SOLVER, *,
                 tight: bool = True) -> None:
        import cvxpy as cp

        n = ltv.n_states
        m = ltv.times_s.size
        self.solver = solver
        self.alpha = cp.Parameter()
        self.P = [cp.Variable((n, n), symmetric=True) for _ in range(m)]
        self.top = cp.Variable()
        eye = np.eye(n)
        P, a = self.P, self.alpha
        cons = [Pk >> eye for Pk in P] + [P[-1] >> P[0], P[0] << self.top * eye]
        for k in range(m - 1):
            h = float(ltv.times_s[k + 1] - ltv.times_s[k])
            A0, A1 = ltv.A[k], ltv.A[k + 1]
            P0, P1 = P[k], P[k + 1]
            D = (P1 - P0) / h
            m00 = D + A0.T @ P0 + P0 @ A0 + 2.0 * a * P0
            m11 = D + A1.T @ P1 + P1 @ A1 + 2.0 * a * P1
            m01 = D + 0.5 * (A0.T @ P1 + P1 @ A0 + A1.T @ P0 + P0 @ A1) + a * (P0 + P1)
            cons += [0.5 * (M + M.T) << 0 for M in (m00, m01, m11)]
        # without the objective a feasibility problem (about a third fewer iterations)
        self.problem = cp.Problem(cp.Minimize(self.top if tight else 0.0), cons)

    def solve(self, alpha: float) -> LMISolution:
        """A candidate Lyapunov function for the decay rate ``alpha``.

        Parameters
        ----------
        alpha : float
            Decay rate [1/s] (negative: a growth rate allowed).
        """
        import cvxpy as cp

        self.alpha.value = float(alpha)
        start = time.perf_counter()
        try:
            with warnings.catch_warnings():
                # "solution may be inaccurate": the candidate is checked exactly anyway
                # (verify_lyapunov), so the status is recorded, not shouted
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(solver=self.solver, **SOLVER_OPTIONS.get(self.solver, {}))
        except cp.error.SolverError as exc:
            return LMISolution(False, f"solver error: {exc}", None,
                               time.perf_counter() - start)
        ok = (self.problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)
              and self.P[0].value is not None)
        return LMISolution(ok, str(self.problem.status),
                           [np.asarray(Pk.value) for Pk in self.P] if ok else None,
                           time.perf_counter() - start)


def lyapunov_lmis_feasible(ltv: PiecewiseLTV, alpha: float, *, solver: str = SOLVER
                           ) -> tuple[bool, str, list[np.ndarray] | None]:
    """Whether the piecewise-linear Lyapunov conditions (:class:`LyapunovLMIs`) hold on
    ``ltv`` with decay rate ``alpha`` [1/s]: (feasible, status, P at the knots or None),
    the candidate checked by :func:`verify_lyapunov`.

    Parameters
    ----------
    ltv : PiecewiseLTV
        The system (its times are the knots of ``P``).
    alpha : float
        Decay rate [1/s] (negative: a growth rate allowed).
    solver : str, optional
        cvxpy solver name (default Clarabel).
    """
    sol = LyapunovLMIs(ltv, solver).solve(alpha)
    if not sol.feasible:
        return False, sol.status, None
    check = verify_lyapunov(ltv, sol.P)
    ok = check.positive and check.decay_rate_per_s >= alpha - ALPHA_TOLERANCE_PER_S
    return ok, sol.status, sol.P if ok else None


class LyapunovCheck(NamedTuple):
    """What a given piecewise-linear Lyapunov matrix proves about a window
    (:func:`verify_lyapunov`).

    Attributes
    ----------
    decay_rate_per_s : float
        The largest ``alpha`` with which every piece's three end-point matrices are
        negative semidefinite [1/s]: ``V' <= -2 alpha V`` on the whole window (-inf if a
        Lyapunov matrix is not positive definite).
    contraction : float
        Bound on ``|x(t1)|_P0 / |x(t0)|_P0`` in the norm of the window's first matrix:
        ``sqrt(lambda_max(P_1^-1 P_0)) exp(-alpha T)``.
    growth_bound : float
        Bound on ``|x(t1)| / |x(t0)|`` (Euclidean): ``sqrt(lambda_max(P_0) /
        lambda_min(P_1)) exp(-alpha T)``.
    positive : bool
        Every ``P_k`` positive definite.
    """

    decay_rate_per_s: float
    contraction: float
    growth_bound: float
    positive: bool


def verify_lyapunov(ltv: PiecewiseLTV, P: list[np.ndarray]) -> LyapunovCheck:
    """Check a candidate Lyapunov matrix on a window in double precision, independently of
    the solver that proposed it: the decay rate it proves and the bounds that follow.

    On each piece the three end-point matrices are ``N + 2 alpha W`` (module docstring:
    ``W = P_0``, ``(P_0 + P_1) / 2``, ``P_1``), so the largest ``alpha`` for which all are
    negative semidefinite is ``min -lambda_max(N, W) / 2`` over the generalized eigenvalue
    problems (``scipy.linalg.eigh``): a fixed ``P`` gives its exact rate without another
    solve.

    Parameters
    ----------
    ltv : PiecewiseLTV
        The window's system (its times are the knots of ``P``).
    P : list of numpy.ndarray
        Symmetric Lyapunov matrices at the knots, shape ``(n_x, n_x)`` each.
    """
    from scipy.linalg import eigh

    Ps = [0.5 * (Pk + Pk.T) for Pk in P]
    if len(Ps) != ltv.times_s.size:
        raise ValueError(f"need one Lyapunov matrix per knot ({ltv.times_s.size}), got "
                         f"{len(Ps)}")
    low = min(float(np.linalg.eigvalsh(Pk)[0]) for Pk in Ps)
    T = float(ltv.times_s[-1] - ltv.times_s[0])
    if not low > 0.0:
        return LyapunovCheck(-np.inf, np.inf, np.inf, False)
    rate = np.inf
    for k in range(ltv.times_s.size - 1):
        h = float(ltv.times_s[k + 1] - ltv.times_s[k])
        A0, A1, P0, P1 = ltv.A[k], ltv.A[k + 1], Ps[k], Ps[k + 1]
        D = (P1 - P0) / h
        for N, W in ((D + A0.T @ P0 + P0 @ A0, P0),
                     (D + 0.5 * (A0.T @ P1 + P1 @ A0 + A1.T @ P0 + P0 @ A1), 0.5 * (P0 + P1)),
                     (D + A1.T @ P1 + P1 @ A1, P1)):
            top = float(eigh(0.5 * (N + N.T), W, eigvals_only=True)[-1])
            rate = min(rate, -0.5 * top)
    first, last = Ps[0], Ps[-1]
    stretch = float(eigh(first, last, eigvals_only=True)[-1])  # lambda_max(P_1^-1 P_0)
    decay = np.exp(-rate * T)
    return LyapunovCheck(
        float(rate), float(np.sqrt(stretch) * decay),
        float(np.sqrt(np.linalg.eigvalsh(first)[-1] / np.linalg.eigvalsh(last)[0]) * decay),
        True)


#: The verdicts of a window: the state decays at a certified rate above the neutral rate;
#: it grows at most at the neutral rate (:data:`flexlv.control.stability.
#: NEUTRAL_GROWTH_RATE_PER_S`, the frozen-time verdicts' own tolerance); or no Lyapunov
#: function of this form bounds it within the neutral rate.
VERDICTS = ("certified", "neutral", "not certified")


def window_verdict(decay_rate_per_s: float, contraction: float, duration_s: float) -> str:
    """:data:`VERDICTS` of a window from its verified decay rate [1/s] and contraction in
    the norm of its first Lyapunov matrix over ``duration_s`` [s].

    Parameters
    ----------
    decay_rate_per_s : float
        Verified Lyapunov decay rate [1/s] (NaN: none found).
    contraction : float
        Bound on ``|x(t1)|_P0 / |x(t0)|_P0`` [-].
    duration_s : float
        Window length [s].
    """
    nu = NEUTRAL_GROWTH_RATE_PER_S
    if not np.isfinite(decay_rate_per_s):
        return "not certified"
    if decay_rate_per_s >= nu and contraction < 1.0:
        return "certified"
    if decay_rate_per_s > -nu and contraction <= np.exp(nu * duration_s):
        return "neutral"
    return "not certified"


@dataclass(frozen=True)
class WindowCertificate:
    """The certificate of one window.

    Attributes
    ----------
    t0_s, t1_s : float
        The window [s].
    verdict : str
        One of :data:`VERDICTS`.
    decay_rate_per_s : float
        The largest verified decay rate ``alpha`` [1/s] (negative: the smallest growth rate
        a Lyapunov function bounds; NaN if none in the searched range).
    contraction : float
        Bound on ``|x(t1)|_P0 / |x(t0)|_P0`` (NaN without a Lyapunov function).
    growth_bound : float
        Bound on ``|x(t1)| / |x(t0)|`` (NaN without one).
    frozen_max_real_per_s : float
        The frozen-time verdict over the window: the largest real part of the models'
        eigenvalues [1/s].
    solves : int
        LMI problems solved.
    solve_time_s : float
        Wall time of the window (solves and checks) [s].
    status : str
        Solver status of the solve that gave the certificate (or of the last one).
    lyapunov_start, lyapunov_end : numpy.ndarray or None
        The Lyapunov matrix at the window's ends, in the loop's coordinates (None without
        one).
    """

    t0_s: float
    t1_s: float
    verdict: str
    decay_rate_per_s: float
    contraction: float
    growth_bound: float
    frozen_max_real_per_s: float
    solves: int
    solve_time_s: float
    status: str
    lyapunov_start: np.ndarray | None = field(default=None, repr=False, compare=False)
    lyapunov_end: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def certified(self) -> bool:
        """Exponentially stable at a certified rate above the neutral rate."""
        return self.verdict == "certified"

    @property
    def holds(self) -> bool:
        """Certified or neutral: the state grows at most at the neutral rate."""
        return self.verdict != "not certified"

    def to_dict(self) -> dict:
        """A JSON-ready record (without the matrices)."""
        return {"t0_s": self.t0_s, "t1_s": self.t1_s, "verdict": self.verdict,
                "certified": self.certified,
                "decay_rate_per_s": _finite(self.decay_rate_per_s),
                "contraction": _finite(self.contraction),
                "growth_bound": _finite(self.growth_bound),
                "frozen_max_real_per_s": self.frozen_max_real_per_s, "solves": self.solves,
                "solve_time_s": self.solve_time_s, "status": self.status}


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _balanced(ltv: PiecewiseLTV) -> tuple[PiecewiseLTV, np.ndarray]:
    """The system in coordinates balanced for its middle matrix, and the transform ``T``
    (``x = T z``)."""
    mid = ltv.A[ltv.A.shape[0] // 2]
    _, T = matrix_balance(mid, permute=False)
    Ti = np.linalg.inv(T)
    return PiecewiseLTV(ltv.times_s, np.einsum("ij,kjl,lm->kim", Ti, ltv.A, T)), T


def certify_window(ltv: PiecewiseLTV, *, alpha_range: tuple[float, float] = (-2.0, 2.0),
                   tolerance: float = ALPHA_TOLERANCE_PER_S,
                   relative_tolerance: float = 0.01, max_solves: int = 12,
                   solver: str = SOLVER) -> WindowCertificate:
    """The largest decay rate the piecewise-linear Lyapunov conditions certify on the whole
    span of ``ltv``: bisection on the rate, every candidate checked exactly
    (:func:`verify_lyapunov`), whose own rate (at least the one asked, often more) raises
    the bracket's floor at once.

    The first rate tried is just below the search's ceiling, the frozen-time decay rate:
    on one piece the conditions at its ends with ``P_1 >= P_0`` need ``A_0 + alpha I`` and
    ``A_1 + alpha I`` Hurwitz, so the least stable end's frozen rate bounds the certified
    one (several pieces: the most stable model's, a search bound only). A slowly varying
    loop is certified there in one solve; otherwise the bisection starts at ``alpha = 0``
    (the question that matters: does the state grow?). The bisection stops at a width of
    ``tolerance`` or ``relative_tolerance`` of the ceiling, whichever is larger.

    Parameters
    ----------
    ltv : PiecewiseLTV
        The system on the window (e.g. :meth:`PiecewiseLTV.window`).
    alpha_range : tuple of float, optional
        Decay rates searched [1/s] (default -2 .. 2).
    tolerance : float, optional
        Width at which the bisection stops [1/s].
    relative_tolerance : float, optional
        Or at this fraction of the ceiling (default 1 %: a rate is not asked to more
        digits than the frozen-time rate that bounds it).
    max_solves : int, optional
        Most LMI problems solved.
    solver : str, optional
        cvxpy solver (default Clarabel).
    """
    start = time.perf_counter()
    z, T = _balanced(ltv)
    frozen_rates = ltv.frozen_growth_rates()
    floor, ceiling = alpha_range
    frozen_ceiling = (-np.max(frozen_rates) if ltv.times_s.size == 2
                      else -np.min(frozen_rates))
    ceiling = min(ceiling, float(frozen_ceiling))
    width = max(tolerance, relative_tolerance * abs(ceiling))
    lmis = LyapunovLMIs(z, solver)
    lo, hi = floor, ceiling
    best: tuple[LyapunovCheck, list[np.ndarray], str] | None = None
    status = ""
    solves = 0
    alpha = float(np.clip(ceiling - 0.5 * width, floor, ceiling))
    while solves < max_solves:
        sol = lmis.solve(alpha)
        solves += 1
        status = sol.status
        check = verify_lyapunov(z, sol.P) if sol.feasible else None
        if check is not None and check.positive and check.decay_rate_per_s >= lo:
            if best is None or check.decay_rate_per_s > best[0].decay_rate_per_s:
                best = (check, sol.P, sol.status)
            lo = max(lo, check.decay_rate_per_s)
            if lo >= hi:
                break
        else:
            hi = alpha
        if hi - lo <= width:
            break
        if best is None and alpha <= floor:
            break
        alpha = 0.0 if (solves == 1 and best is None and floor < 0.0 < hi) else 0.5 * (lo + hi)
    frozen = float(np.max(frozen_rates))
    t0, t1 = float(ltv.times_s[0]), float(ltv.times_s[-1])
    elapsed = time.perf_counter() - start
    if best is None:
        return WindowCertificate(t0, t1, "not certified", float("nan"), float("nan"),
                                 float("nan"), frozen, solves, elapsed, status)
    check, P, status = best
    Ti = np.linalg.inv(T)
    # back to the loop's coordinates: V = z^T P z = x^T (T^-T P T^-1) x (a similarity
    # leaves the rate and the contraction alone; the Euclidean bound is the loop's own)
    first, last = Ti.T @ P[0] @ Ti, Ti.T @ P[-1] @ Ti
    growth = float(np.sqrt(np.linalg.eigvalsh(first)[-1] / np.linalg.eigvalsh(last)[0])
                   * np.exp(-check.decay_rate_per_s * (t1 - t0)))
    return WindowCertificate(
        t0, t1, window_verdict(check.decay_rate_per_s, check.contraction, t1 - t0),
        check.decay_rate_per_s, check.contraction, growth, frozen, solves, elapsed, status,
        first, last)


def certify_windows(ltv: PiecewiseLTV, windows_s: list[tuple[float, float]],
                     knot_step_s: float | None, alpha_range: tuple[float, float],
                     tolerance: float) -> list[WindowCertificate]:
    """Certify consecutive windows in this process (the unit of work of a worker).

    Parameters
    ----------
    ltv : PiecewiseLTV
        The whole system.
    windows_s : list of (float, float)
        Windows [s].
    knot_step_s : float or None
        Knot spacing inside each window [s].
    alpha_range : tuple of float
        Decay rates searched [1/s].
    tolerance : float
        Width at which each bisection stops [1/s].
    """
    return [certify_window(ltv.window(a, b, knot_step_s), alpha_range=alpha_range,
                           tolerance=tolerance) for a, b in windows_s]


@dataclass(frozen=True)
class LTVCertificate:
    """Certificates of consecutive windows of a time-varying loop.

    Attributes
    ----------
    windows : tuple of WindowCertificate
        One per window, in time order.
    label : str
        What was certified (vehicle, filter, axis, loop).
    knot_step_s : float or None
        The Lyapunov matrix's knot spacing [s] (None: the models' times).
    wall_time_s : float
        Wall time of the whole certificate [s] (windows in parallel: less than the sum of
        their times).
    meta : dict
        What else the caller records (vehicle, filter, loop, axis).
    """

    windows: tuple[WindowCertificate, ...]
    label: str = ""
    knot_step_s: float | None = None
    wall_time_s: float = 0.0
    meta: dict = field(default_factory=dict)

    @property
    def certified(self) -> bool:
        """Every window certified."""
        return all(w.certified for w in self.windows)

    @property
    def holds(self) -> bool:
        """Every window certified or neutral."""
        return all(w.holds for w in self.windows)

    def counts(self) -> dict[str, int]:
        """Windows per verdict (:data:`VERDICTS`)."""
        return {v: sum(w.verdict == v for w in self.windows) for v in VERDICTS}

    @property
    def growth_bound(self) -> float:
        """Bound on ``|x(end)| / |x(start)|`` over all the windows (the product: each
        window's Euclidean bound chained)."""
        total = float(np.sum([np.log(w.growth_bound) for w in self.windows]))
        # beyond double precision's range the bound is no bound at all: inf, not a warning
        return float(np.exp(total)) if total < 709.0 else float("inf")

    def chained_contraction(self) -> float | None:
        """Bound on ``|x(end)|_P / |x(start)|_P`` over consecutive windows, each window's
        contraction times the change of norm where one window's last Lyapunov matrix meets
        the next one's first (``sqrt(lambda_max(P_end^-1 P_next))``), in the norms of the
        first window's first matrix and the last window's last one. None if a window has no
        Lyapunov function or the windows leave a gap."""
        from scipy.linalg import eigh

        ws = self.windows
        if not ws or any(w.lyapunov_start is None for w in ws):
            return None
        log = 0.0
        for k, w in enumerate(ws):
            log += float(np.log(w.contraction))
            if k + 1 < len(ws):
                nxt = ws[k + 1]
                if abs(nxt.t0_s - w.t1_s) > 1e-9:
                    return None
                log += 0.5 * float(np.log(eigh(nxt.lyapunov_start, w.lyapunov_end,
                                                eigvals_only=True)[-1]))
        return float(np.exp(log))

    @property
    def solve_time_s(self) -> float:
        """Solver wall time of all windows [s] (their sum)."""
        return float(sum(w.solve_time_s for w in self.windows))

    def to_pandas(self):  # noqa: ANN201
        """One row per window."""
        import pandas as pd

        return pd.DataFrame([w.to_dict() for w in self.windows])

    def to_dict(self) -> dict:
        """A JSON-ready record."""
        return {"label": self.label, "certified": self.certified, "holds": self.holds,
                "counts": self.counts(), "growth_bound": _finite(self.growth_bound),
                "chained_contraction": self.chained_contraction(),
                "solve_time_s": self.solve_time_s, "wall_time_s": self.wall_time_s,
                "knot_step_s": self.knot_step_s, "solver": SOLVER, **self.meta,
                "windows": [w.to_dict() for w in self.windows]}


@checked_arguments(minimum={"workers": 1})
def certify_ltv(ltv: PiecewiseLTV, windows_s: Sequence[tuple[float, float]], *,
                knot_step_s: float | None = None, label: str = "",
                alpha_range: tuple[float, float] = (-2.0, 2.0),
                tolerance: float = ALPHA_TOLERANCE_PER_S, workers: int = 1
                ) -> LTVCertificate:
    """Certify each window of ``ltv`` (:func:`certify_window`), the windows shared among
    ``workers`` processes.

    Parameters
    ----------
    ltv : PiecewiseLTV
        The whole system.
    windows_s : list of (float, float)
        Windows [s].
    knot_step_s : float, optional
        Knot spacing of the Lyapunov matrix inside each window [s].
    label : str, optional
        What is certified.
    alpha_range : tuple of float, optional
        Decay rates searched [1/s].
    tolerance : float, optional
        Width at which each window's bisection stops [1/s].
    workers : int, optional
        Processes (default 1).
    """
    start = time.perf_counter()
    pairs = np.asarray(windows_s, float)
    if pairs.ndim != 2 or pairs.shape[1] != 2 or not np.all(np.isfinite(pairs)) or np.any(
            pairs[:, 1] <= pairs[:, 0]):
        raise FlexlvInputError(f"windows_s: expected (start, end) pairs with start < end, "
                               f"got {windows_s!r}")
    windows = [(float(a), float(b)) for a, b in pairs]
    with WindowPool(workers) as pool:
        cert = certify_in_pool(ltv, windows, pool, knot_step_s=knot_step_s,
                               alpha_range=alpha_range, tolerance=tolerance, label=label)
    return replace(cert, wall_time_s=time.perf_counter() - start)


def certify_in_pool(ltv: PiecewiseLTV, windows_s: list[tuple[float, float]],
                    pool: WindowPool, *, knot_step_s: float | None = None,
                    alpha_range: tuple[float, float] = (-2.0, 2.0),
                    tolerance: float = ALPHA_TOLERANCE_PER_S, label: str = ""
                    ) -> LTVCertificate:
    """:func:`certify_ltv` on workers already started (a caller that keeps them for more
    work, e.g. the gain search); the windows are taken as given.

    Parameters
    ----------
    ltv : PiecewiseLTV
        The whole system.
    windows_s : list of (float, float)
        Windows [s].
    pool : WindowPool
        The workers.
    knot_step_s : float, optional
        Knot spacing of the Lyapunov matrix inside each window [s].
    alpha_range : tuple of float, optional
        Decay rates searched [1/s].
    tolerance : float, optional
        Width at which each window's bisection stops [1/s].
    label : str, optional
        What is certified.
    """
    start = time.perf_counter()
    done = pool.map(certify_windows, [(ltv, c, knot_step_s, alpha_range, tolerance)
                                      for c in pool.split(windows_s)])
    by_start = {w.t0_s: w for part in done for w in part}
    return LTVCertificate(tuple(by_start[a] for a, _ in windows_s), label=label,
                          knot_step_s=knot_step_s, wall_time_s=time.perf_counter() - start)


class WindowPool:
    """Worker processes kept for the whole of a certificate and its gain search (spawned
    once: each imports cvxpy once), or this process when ``workers`` is 1.

    Parameters
    ----------
    workers : int
        Processes.
    """

    def __init__(self, workers: int = 1) -> None:
        self.workers = max(1, int(workers))
        self._pool = None

    def __enter__(self) -> WindowPool:
        if self.workers > 1:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            self._pool = ProcessPoolExecutor(
                max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"))
        return self

    def __exit__(self, *exc: object) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None

    def map(self, fn, tasks: list[tuple]) -> list:  # noqa: ANN001
        """``[fn(*task) for task in tasks]`` in task order, over the workers.

        Parameters
        ----------
        fn : callable
            A module-level function (picklable).
        tasks : list of tuple
            Its arguments, one tuple per call.
        """
        if self._pool is None or len(tasks) <= 1:
            return [fn(*task) for task in tasks]
        return list(self._pool.map(fn, *zip(*tasks, strict=True)))

    def split(self, items: list) -> list[list]:
        """``items`` dealt round-robin into one chunk per worker (fewer if fewer items).

        Parameters
        ----------
        items : list
            What is shared out.
        """
        n = max(1, min(self.workers, len(items)))
        return [items[i::n] for i in range(n)]


def _proves_balanced(z: PiecewiseLTV, Pz: list[np.ndarray]) -> bool:
    check = verify_lyapunov(z, Pz)
    duration = float(z.times_s[-1] - z.times_s[0])
    return check.positive and window_verdict(check.decay_rate_per_s, check.contraction,
                                             duration) != "not certified"


def proves_window(ltv: PiecewiseLTV, lyapunov: list[np.ndarray], *,
                  balanced: tuple[PiecewiseLTV, np.ndarray] | None = None) -> bool:
    """Whether the given Lyapunov matrices (loop coordinates, one per knot) prove that the
    window holds (certified or neutral), checked exactly (:func:`verify_lyapunov`).

    Parameters
    ----------
    ltv : PiecewiseLTV
        The window's system.
    lyapunov : list of numpy.ndarray
        Matrices at its knots, loop coordinates.
    balanced : tuple, optional
        The window already balanced (system, transform), if at hand.
    """
    if len(lyapunov) != ltv.times_s.size:
        return False
    z, T = balanced or _balanced(ltv)
    return _proves_balanced(z, [T.T @ P @ T for P in lyapunov])


def window_holds(ltv: PiecewiseLTV, lyapunov: list[np.ndarray] | None = None,
                 solver: str = SOLVER) -> tuple[bool, list[np.ndarray] | None, int]:
    """Whether a window's state grows at most at the neutral rate (verdict certified or
    neutral, :func:`window_verdict`): first with the given Lyapunov matrices at its knots
    (loop coordinates; checked, no solve), else by one feasibility solve at ``alpha =
    -nu / 2``. Returns (holds, the matrices that prove it in loop coordinates or None, solves).

    Parameters
    ----------
    ltv : PiecewiseLTV
        The window's system (its times are the knots).
    lyapunov : list of numpy.ndarray, optional
        Candidate matrices at the knots, loop coordinates (e.g. a nearby gain's).
    solver : str, optional
        cvxpy solver.
    """
    nu = NEUTRAL_GROWTH_RATE_PER_S
    z, T = _balanced(ltv)
    if lyapunov is not None and proves_window(ltv, lyapunov, balanced=(z, T)):
        return True, list(lyapunov), 0
    # asked at half the neutral rate: a candidate at the edge of what is asked fails the
    # check by the solver's tolerance
    sol = LyapunovLMIs(z, solver, tight=False).solve(-0.5 * nu)
    if sol.feasible and _proves_balanced(z, sol.P):
        Ti = np.linalg.inv(T)
        return True, [Ti.T @ P @ Ti for P in sol.P], 1
    return False, None, 1


def windows_hold(ltv: PiecewiseLTV, windows_s: list[tuple[float, float]],
                  lyapunov: list, stop_at_first: bool) -> list[tuple]:
    """:func:`window_holds` for each window in order (the unit of work of a worker); with
    ``stop_at_first`` the rest are skipped after a window that does not hold. Returns
    ``(t0, t1, holds, proof, solves)`` per window judged.

    Parameters
    ----------
    ltv : PiecewiseLTV
        The whole system.
    windows_s : list of (float, float)
        Windows [s].
    lyapunov : list
        Per window, candidate matrices at its knots (or None).
    stop_at_first : bool
        Stop after the first window that does not hold.
    """
    out = []
    for (a, b), P in zip(windows_s, lyapunov, strict=True):
        ok, proof, solves = window_holds(ltv.window(a, b), P)
        out.append((a, b, ok, proof, solves))
        if stop_at_first and not ok:
            break
    return out


