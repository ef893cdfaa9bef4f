"""Independent oracles of the loop-margin tests (tests only; nothing here imports flexlv).

``python_control_margins`` is python-control's ``stability_margins`` answer, assembled
here into the same fields the tests read off flexlv's ``LoopMargins`` (gain margins at
the phase crossovers, phase margins at the gain crossovers, the worst of each, closed-loop
stability from the poles of ``control.feedback(L, 1)``); ``nyquist_encirclements`` counts
the Nyquist encirclements by the argument principle on its own evaluation of ``L(s)`` and
its own frequency grid. Both use only python-control, numpy and scipy, so an error in
flexlv.control.margins (its response evaluation, grid, wrapping or stability decision) is
not shared with the reference it is tested against.

Conventions (the textbook ones, e.g. Ogata, Modern Control Engineering, 5th ed., 7-6):
unity negative feedback; ``GM [dB] = -20 log10 |L(j w_pc)|`` at a phase crossover
(``arg L = -180 deg``), negative when the gain may only be *reduced*; ``PM [deg] = 180 +
arg L(j w_gc)`` at a gain crossover (``|L| = 1``), wrapped to ``(-180, 180]``.

Closed-loop stability: a pole's growth rate is ``Re p`` (continuous) or ``ln|z| / dt``
(discrete); the loop is stable when no pole grows faster than the neutral tolerance
``ln(1.02) / 200 s = 9.9e-5 1/s`` (a 2 % growth over a 200-s first-stage burn, the
tolerance docs/decisions.md #71 states for flexlv's verdicts, typed here), and no
oscillating pole (``|Im s| >= 1e-3 rad/s``) sits within that tolerance of the boundary (a
loop exactly at a gain margin oscillates: unstable). The test loops that use this are
far from the boundary (their fastest poles grow or decay at 0.1 1/s or more), so the
tolerance decides nothing there; it is written out so that a pole sitting on the
boundary (an integrator) is not judged by round-off.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import control
import numpy as np

#: Growth rate [1/s] within which a real closed-loop pole is neutral (not unstable):
#: ln(1.02) / 200 s.
NEUTRAL_RATE_PER_S = math.log(1.02) / 200.0
#: Below this |Im s| [rad/s] a neutral pole is a drift or an integrator, above it an
#: undamped oscillation (unstable).
DRIFT_RAD_S = 1e-3


@dataclass(frozen=True)
class GainMargin:
    """``-20 log10 |L|`` [dB] at one phase crossover, and its frequency [rad/s]."""

    db: float
    rad_s: float


@dataclass(frozen=True)
class PhaseMargin:
    """``180 + arg L`` [deg] wrapped to (-180, 180] at one gain crossover [rad/s]."""

    deg: float
    rad_s: float


@dataclass(frozen=True)
class OracleMargins:
    """The margins of one loop as the oracle computes them.

    Attributes
    ----------
    gain_margins, phase_margins : tuple
        Every crossing, sorted by frequency.
    worst_gain_margin_db : float
        The gain margin of smallest magnitude, its sign kept (``inf`` if none).
    phase_margin_deg : float
        The phase margin of smallest magnitude, its sign kept (``inf`` if none).
    closed_loop_poles : tuple of complex
        Poles of ``control.feedback(L, 1)`` (s or z plane, as ``L``).
    closed_loop_stable : bool
        No pole grows beyond the neutral tolerance (module docstring).
    """

    gain_margins: tuple[GainMargin, ...]
    phase_margins: tuple[PhaseMargin, ...]
    worst_gain_margin_db: float
    phase_margin_deg: float
    closed_loop_poles: tuple[complex, ...]
    closed_loop_stable: bool

    @property
    def upper_gain_margin_db(self) -> float:
        """Smallest positive gain margin [dB] (the allowed gain increase), ``inf`` if none."""
        pos = [g.db for g in self.gain_margins if g.db > 0.0]
        return min(pos) if pos else math.inf

    @property
    def lower_gain_margin_db(self) -> float:
        """Negative gain margin nearest 0 dB [dB] (the allowed reduction), ``-inf`` if none."""
        neg = [g.db for g in self.gain_margins if g.db < 0.0]
        return max(neg) if neg else -math.inf


@dataclass(frozen=True)
class NyquistCount:
    """Nyquist-criterion count for unity negative feedback.

    Attributes
    ----------
    encirclements : int
        ``N``: net *clockwise* encirclements of -1 by ``L`` along the Nyquist contour
        (imaginary axis indented to the right around imaginary-axis poles, closed through
        the right half plane).
    open_loop_rhp_poles : int
        ``P``: open-loop poles in the open right half plane.
    closed_loop_rhp_poles : int
        ``Z = N + P``: closed-loop poles in the right half plane.
    min_return_difference : float
        ``min |1 + L|`` along the contour [-]; close to 0 means a closed-loop pole on (or
        next to) the imaginary axis, and the count is then not trustworthy.
    """

    encirclements: int
    open_loop_rhp_poles: int
    closed_loop_rhp_poles: int
    min_return_difference: float

    @property
    def stable(self) -> bool:
        """``Z == 0`` and the contour stays clear of -1."""
        return self.closed_loop_rhp_poles == 0 and self.min_return_difference > 1e-9


def _sample_time(L: control.LTI) -> float:
    """0 for a continuous loop, the numeric sample time of a discrete one."""
    dt = L.dt
    if dt is None or dt is False or dt == 0:
        return 0.0
    if dt is True:
        raise ValueError("a discrete loop needs a numeric sample time")
    return float(dt)


def _require_siso(L: control.LTI) -> None:
    if not isinstance(L, control.LTI) or L.ninputs != 1 or L.noutputs != 1:
        raise ValueError("the oracles take a SISO python-control system")


def _wrap_deg(x: float) -> float:
    """An angle [deg] wrapped to (-180, 180]."""
    return float(x - 360.0 * math.ceil((x - 180.0) / 360.0))


def closed_loop_stable(poles: np.ndarray, dt: float = 0.0) -> bool:
    """The module docstring's decision on closed-loop poles (s plane, or z plane with
    sample time ``dt`` [s])."""
    p = np.atleast_1d(np.asarray(poles, complex))
    if dt > 0.0:
        p = p[np.abs(p) > 0.0]  # a pole at z = 0 is a pure delay: stable
        s = np.log(p) / dt
    else:
        s = p
    growing = s.real > NEUTRAL_RATE_PER_S
    oscillating_on_boundary = (np.abs(s.real) <= NEUTRAL_RATE_PER_S) & (np.abs(s.imag)
                                                                        >= DRIFT_RAD_S)
    return not bool(np.any(growing | oscillating_on_boundary))


def python_control_margins(L: control.LTI) -> OracleMargins:
    """python-control's ``stability_margins(L, returnall=True)`` in the oracle's form.

    Parameters
    ----------
    L : control.TransferFunction or control.StateSpace
        SISO open loop, continuous or discrete (numeric sample time).

    Returns
    -------
    OracleMargins
        ``db = 20 log10(gm)``, phase margins wrapped to ``(-180, 180]``; the crossings are
        python-control's (real roots of polynomials in ``omega``), unchecked; the
        closed-loop poles from ``control.feedback(L, 1)``.
    """
    _require_siso(L)
    gm, pm, _sm, wpc, wgc, _wms = control.stability_margins(L, returnall=True)
    with np.errstate(divide="ignore"):
        gms = sorted((GainMargin(db=float(20.0 * np.log10(g)), rad_s=float(x))
                      for g, x in zip(np.atleast_1d(gm), np.atleast_1d(wpc), strict=True)),
                     key=lambda g: g.rad_s)
    pms = sorted((PhaseMargin(deg=_wrap_deg(float(p)), rad_s=float(x))
                  for p, x in zip(np.atleast_1d(pm), np.atleast_1d(wgc), strict=True)),
                 key=lambda p: p.rad_s)
    worst_gm = min((g.db for g in gms), key=abs, default=math.inf)
    worst_pm = min((p.deg for p in pms), key=abs, default=math.inf)
    poles = np.atleast_1d(control.feedback(L, 1).poles()).astype(complex)
    return OracleMargins(gain_margins=tuple(gms), phase_margins=tuple(pms),
                         worst_gain_margin_db=float(worst_gm), phase_margin_deg=float(worst_pm),
                         closed_loop_poles=tuple(complex(p) for p in poles),
                         closed_loop_stable=closed_loop_stable(poles, _sample_time(L)))


def _evaluator(L: control.LTI) -> Callable[[np.ndarray], np.ndarray]:
    """``s -> L(s)`` for an array of complex ``s``: the transfer function's polynomials by
    Horner's rule, or a state space's ``C (sI - A)^-1 B + D`` by one linear solve per
    point."""
    if isinstance(L, control.TransferFunction):
        num = np.asarray(L.num[0][0], float)
        den = np.asarray(L.den[0][0], float)

        def ev_tf(s: np.ndarray) -> np.ndarray:
            s = np.asarray(s, complex)
            with np.errstate(all="ignore"):
                return np.polyval(num, s) / np.polyval(den, s)

        return ev_tf
    A, B, C, D = (np.asarray(m, float) for m in (L.A, L.B, L.C, L.D))
    eye = np.eye(A.shape[0])

    def ev_ss(s: np.ndarray) -> np.ndarray:
        s = np.atleast_1d(np.asarray(s, complex))
        x = np.linalg.solve(s[:, None, None] * eye - A, np.broadcast_to(B, (s.size, *B.shape)))
        return (C @ x)[:, 0, 0] + D[0, 0]

    return ev_ss


def _contour_grid(roots: np.ndarray) -> np.ndarray:
    """Initial samples of the imaginary axis [rad/s]: 20000 log-spaced points two decades
    beyond the root magnitudes (at least 1e-3 .. 1e3 rad/s), plus 801 points across
    ``wn (1 +- 5 max(|zeta|, 1e-4))`` around every lightly damped (``|zeta| < 0.3``) root,
    so that no resonance falls between two samples (the bisection of
    :func:`nyquist_encirclements` refines from there)."""
    mags = np.abs(roots)
    mags = mags[np.isfinite(mags) & (mags > 1e-12)]
    lo = min(1e-3, 1e-2 * float(mags.min())) if mags.size else 1e-3
    hi = max(1e3, 1e2 * float(mags.max())) if mags.size else 1e3
    parts = [np.geomspace(lo, hi, 20000)]
    for r in roots:
        wn = abs(r)
        if wn <= 1e-12 or r.imag <= 0.0:
            continue
        zeta = -r.real / wn
        if abs(zeta) < 0.3:
            hw = 5.0 * max(abs(zeta), 1e-4) * wn
            parts.append(np.linspace(max(wn - hw, lo), wn + hw, 801))
    return np.unique(np.concatenate(parts))


def nyquist_encirclements(
    L: control.LTI,
    n_rhp_open_loop: int | None = None,
    *,
    omega: np.ndarray | None = None,
    max_step_rad: float = 0.3,
    max_passes: int = 60,
) -> NyquistCount:
    """Closed-loop right-half-plane poles by the Nyquist criterion, ``Z = N + P``.

    The argument of ``1 + L(s)`` is accumulated along the upper half of the Nyquist
    contour: a quarter circle of radius ``eps`` around poles at the origin, the
    imaginary axis (semicircles of radius ``eps`` to the right of imaginary-axis poles),
    and a quarter circle of radius ``R`` back to the real axis, where ``R`` exceeds the
    Fujiwara bound on the roots of the closed-loop characteristic polynomial.  The lower
    half contributes the same by conjugate symmetry.  Samples are bisected until the
    argument moves by less than ``max_step_rad`` between neighbours, so the unwrapping is
    unambiguous.

    Parameters
    ----------
    L : control.TransferFunction or control.StateSpace
        Continuous-time SISO open loop, unity negative feedback.
    n_rhp_open_loop : int, optional
        ``P``, the open-loop poles in the open right half plane; default: counted from
        ``L.poles()`` (poles within a relative ``1e-9`` of the imaginary axis are taken
        as on it and indented around).
    omega : ndarray, optional
        Initial samples of the imaginary axis [rad/s]; default :func:`_contour_grid`.
    max_step_rad : float
        Largest accepted change of ``arg(1 + L)`` between neighbouring samples [rad].
    max_passes : int
        Bisection passes before giving up (``RuntimeError``).

    Returns
    -------
    NyquistCount
    """
    _require_siso(L)
    if _sample_time(L) > 0.0:
        raise ValueError("nyquist_encirclements takes a continuous-time loop")
    ev = _evaluator(L)
    poles = np.atleast_1d(L.poles()).astype(complex)
    zeros = np.atleast_1d(L.zeros()).astype(complex)
    scale = np.maximum(np.abs(poles), 1.0)
    on_axis = np.abs(poles.real) <= 1e-9 * scale
    if n_rhp_open_loop is None:
        n_rhp_open_loop = int(np.sum((poles.real > 0.0) & ~on_axis))
    origin = on_axis & (np.abs(poles) <= 1e-9)
    axis_w = np.unique(np.round(poles[on_axis & ~origin & (poles.imag > 0)].imag, 12))

    roots = np.concatenate([poles, zeros])
    nz = np.abs(roots)[np.abs(roots) > 1e-9]
    w = _contour_grid(roots) if omega is None else np.unique(np.asarray(omega, dtype=float))
    w = w[w > 0.0]
    # Radius of the closing arc: beyond every closed-loop root (Fujiwara bound).
    tf = control.tf(L) if not isinstance(L, control.TransferFunction) else L
    num, den = np.atleast_1d(tf.num[0][0]), np.atleast_1d(tf.den[0][0])
    char = np.polyadd(den, num)
    char = np.trim_zeros(char, "f")
    if char.size > 1:
        k = np.arange(1, char.size)
        fuj = 2.0 * float(np.max(np.abs(char[1:] / char[0]) ** (1.0 / k)))
    else:
        fuj = 0.0
    R = max(float(w[-1]), 10.0 * float(nz.max()) if nz.size else 0.0, 2.0 * fuj, 1.0)
    eps0 = 1e-3 * min(float(w[0]), float(nz.min()) if nz.size else 1.0)

    pieces: list[tuple[Callable[[np.ndarray], np.ndarray], np.ndarray]] = []
    quarter = np.linspace(0.0, 1.0, 65)
    if np.any(origin):
        pieces.append((lambda t: eps0 * np.exp(0.5j * np.pi * t), quarter))
        start = eps0
    else:
        start = 0.0
    for wk in axis_w:
        others = np.abs(roots - 1j * wk)
        others = others[others > 1e-9 * wk]
        ek = 1e-3 * min(wk, float(others.min()) if others.size else wk)
        seg = np.concatenate([[start], w[(w > start) & (w < wk - ek)], [wk - ek]])
        pieces.append((lambda t: 1j * t, seg))
        pieces.append(
            (lambda t, wk=wk, ek=ek: 1j * wk + ek * np.exp(1j * np.pi * (t - 0.5)), quarter)
        )
        start = wk + ek
    top = w[(w > start) & (w < R)]
    ext = np.geomspace(max(float(w[-1]), start, 1e-300), R, 200) if R > w[-1] else []
    seg = np.unique(np.concatenate([[start], top, ext, [R]]))
    pieces.append((lambda t: 1j * t, seg))
    pieces.append((lambda t: R * np.exp(0.5j * np.pi * (1.0 - t)), quarter))

    total = 0.0
    fmin = math.inf
    for fun, t in pieces:
        f = 1.0 + ev(fun(t))
        for _ in range(max_passes):
            step = np.angle(f[1:] / f[:-1])
            bad = np.nonzero(~(np.abs(step) <= max_step_rad))[0]
            if bad.size == 0:
                break
            tm = 0.5 * (t[bad] + t[bad + 1])
            fm = 1.0 + ev(fun(tm))
            t = np.insert(t, bad + 1, tm)
            f = np.insert(f, bad + 1, fm)
        else:
            raise RuntimeError("nyquist_encirclements: argument of 1 + L not resolved")
        total += float(np.sum(np.angle(f[1:] / f[:-1])))
        fmin = min(fmin, float(np.min(np.abs(f))))
    turns = total / np.pi  # full contour = 2 x upper half; / (2 pi)
    n_ccw = round(turns)
    if abs(turns - n_ccw) > 0.05:
        raise RuntimeError(f"nyquist_encirclements: non-integer winding {turns:.3f}")
    n_cw = -int(n_ccw)
    return NyquistCount(
        encirclements=n_cw,
        open_loop_rhp_poles=int(n_rhp_open_loop),
        closed_loop_rhp_poles=n_cw + int(n_rhp_open_loop),
        min_return_difference=fmin,
    )
