"""Stability margins of a SISO attitude loop, checked independently of python-control.

The open loop ``L(s)`` is the loop broken at the actuator (or the sensor) of the attitude
controller, with unity *negative* feedback closing it: ``T = L / (1 + L)``.  An
aerodynamically unstable launch vehicle gives a *conditionally stable* loop:

* a real right-half-plane pole (the aerodynamic divergence);
* a low-frequency phase crossover where ``|L| > 1``: the "aerodynamic" gain margin, how far
  the gain may be *reduced*, reported as a negative dB number;
* a gain crossover with its phase margin;
* a high-frequency phase crossover: the "rigid-body" gain margin, a positive dB number;
* lightly damped bending peaks (``zeta ~ 0.015``) around which the phase turns fast and
  may cross -180 deg many times.

python-control's :func:`control.stability_margins` finds the crossings as the real roots of
high-order polynomials in ``omega`` and keeps only roots whose imaginary part is *exactly*
zero, which is fragile for lightly damped systems.  :func:`loop_margins` is an independent
evaluation: the crossings are bracketed by sign changes on a dense frequency grid refined
around every lightly damped pole and zero (:func:`frequency_grid`) and polished with
:func:`scipy.optimize.brentq` on the exact response ``L(j omega)``.  The phase crossovers are
found without unwrapping any phase: they are the roots of ``Im L(j omega) / |L(j omega)|``
at which ``Re L(j omega) < 0``. The test oracles (tests/margin_oracles.py, which import
nothing from flexlv) give python-control's answer in a record of their own and count the
Nyquist encirclements to cross-check the closed-loop stability (from the closed-loop
poles) with the Nyquist criterion.

Discrete-time loops (a python-control system with a sample time ``dt > 0``, e.g. the
flight computer's sampled loop) are handled by the same functions: ``L`` is evaluated on
the unit circle, ``L(exp(j omega dt))``, for ``0 < omega < pi / dt`` (Nyquist), the lightly
damped roots are mapped to the s plane by ``s = ln(z) / dt`` for the grid refinement, and a
closed-loop pole is stable when ``|z| < 1``. ``nyquist_encirclements`` is
continuous-time only.

Reading the margins (the one convention of the CLI, ``margins.json`` and the report;
docs/theory.md, "Margin conventions"):

* **gain increase margin** [dB, positive]: how far the loop gain may be *raised* before the
  closed loop goes unstable (the smallest positive :attr:`GainMargin.db`, at its phase
  crossover);
* **gain reduction margin** [dB, positive]: how far it may be *lowered* (minus the negative
  :attr:`GainMargin.db` nearest 0 dB: the low-frequency "aerodynamic" margin of an
  aerodynamically unstable vehicle, at its phase crossover);
* **phase margin** [deg, positive]: the smallest phase change that puts the Nyquist plot on
  -1, at the gain crossover it belongs to, with its direction: ``lag`` (the usual one: the
  phase may be *delayed* by that much) or ``lead`` (a conditionally stable loop whose
  crossover lies beyond -180 deg: the phase may be *advanced* by that much);
* **disk margin** ``alpha`` (:func:`disk_margin`): the radius of the largest disk of
  simultaneous gain and phase variations ``f in D(alpha, skew)`` the closed loop tolerates,
  with its gain range (increase and reduction, dB) and phase (deg).

The signed fields (``GainMargin.db``, ``worst_gain_margin_db``, ``phase_margin_deg``) are
kept for compatibility: their sign is the direction (negative gain margin: a reduction;
negative wrapped phase margin: a lead).

All frequencies are in rad/s, gains in dB (``20 log10``), phases in degrees, times in s.
The functions are pure: no file I/O, no plotting.

Why one long module: the classical margins, the disk margin and the peaks share one
frequency grid, one response evaluation (continuous or discrete) and one closed-loop
stability decision; split, those would become cross-module private names.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
from scipy.linalg import matrix_balance, schur
from scipy.optimize import brentq, minimize_scalar

from flexlv.control.stability import (
    NEUTRAL_GROWTH_RATE_PER_S,
    RootStability,
    classify_roots,
    growth_rates,
)
from flexlv.validation import checked_arguments

__all__ = [
    "DiskMargin",
    "disk_margin",
    "loop_and_disk_margins",
    "readable_margins",
    "loop_response",
    "GainMargin",
    "GainPeak",
    "LoopMargins",
    "PhaseMargin",
    "StepMetrics",
    "closed_loop_step",
    "disk_gain_phase",
    "margins_text",
    "frequency_grid",
    "loop_margins",
    "peak_gain",
    "peak_gain_db",
]

#: Default lower / upper ends of the frequency grid [rad/s].
DEFAULT_WMIN = 1e-3
DEFAULT_WMAX = 1e3
#: Default number of log-spaced points of the base grid.
DEFAULT_N = 20000
#: Relative tolerance on the real part of a closed-loop pole for a step response to have
#: a final value (:func:`closed_loop_step`; the stability verdicts use
#: :mod:`flexlv.control.stability`).
DEFAULT_STABILITY_RTOL = 1e-8


# --------------------------------------------------------------------------------------
# Result types
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GainMargin:
    """Gain margin at one phase crossover (``arg L = -180 deg`` mod 360).

    Attributes
    ----------
    db : float
        ``-20 log10 |L(j omega)|`` [dB]: the gain change that puts the Nyquist plot on
        the -1 point.  Positive: the gain may be raised by this much; negative: it may be
        lowered by ``|db|`` (the low-frequency "aerodynamic" margin of an unstable vehicle).
        ``+inf`` where ``|L| = 0`` at the crossing.
    rad_s : float
        Phase-crossover frequency [rad/s]; ``0.0`` for a crossover at DC (a type-0 loop
        with ``L(0) < 0``, e.g. a PD loop around an aerodynamically unstable plant).
    """

    db: float
    rad_s: float


@dataclass(frozen=True)
class PhaseMargin:
    """Phase margin at one gain crossover (``|L(j omega)| = 1``).

    Attributes
    ----------
    deg : float
        ``180 + arg L(j omega)`` [deg], wrapped to ``(-180, 180]``.
    rad_s : float
        Gain-crossover frequency [rad/s].
    """

    deg: float
    rad_s: float


@dataclass(frozen=True)
class LoopMargins:
    """All classical margins of a SISO loop and the stability of its closed loop.

    Attributes
    ----------
    gain_margins : tuple of GainMargin
        One per phase crossover, sorted by frequency.
    phase_margins : tuple of PhaseMargin
        One per gain crossover, sorted by frequency.
    phase_margin_deg : float
        The phase margin of smallest magnitude (its sign kept) [deg]; ``inf`` when ``|L|``
        never crosses 1.
    phase_margin_rad_s : float
        Its gain-crossover frequency [rad/s]; ``nan`` when there is none.
    worst_gain_margin_db : float
        The gain margin of smallest magnitude, *its sign kept* [dB]: negative when the
        nearest destabilising gain change is a reduction.  ``inf`` when there is no phase
        crossover.
    worst_gain_margin_rad_s : float
        Its phase-crossover frequency [rad/s]; ``nan`` when there is none.
    stability_margin : float
        ``min |1 + L(j omega)|`` over the grid, refined [-] (python-control's ``sm``).
    stability_margin_rad_s : float
        Where that minimum is [rad/s].
    closed_loop_poles : tuple of complex
        Poles of ``control.feedback(L, 1)`` [rad/s], sorted by real part, largest first.
    closed_loop_stable : bool
        No closed-loop pole grows faster than the neutral tolerance
        (:func:`flexlv.control.stability.classify_roots`: growth rate ``Re p``, or
        ``ln|z| / dt`` of a discrete loop, at most 9.9e-5 1/s); a neutral pole (a drift,
        an integrator) is not an instability and is listed in ``neutral_poles``.
    method : str
        ``"grid+brentq"`` (:func:`loop_margins`; the test oracles' python-control
        record is their own, tests/margin_oracles.py).
    neutral_poles : tuple of complex
        The closed-loop poles within the neutral tolerance (s or z plane, as the loop).
    """

    gain_margins: tuple[GainMargin, ...]
    phase_margins: tuple[PhaseMargin, ...]
    phase_margin_deg: float
    phase_margin_rad_s: float
    worst_gain_margin_db: float
    worst_gain_margin_rad_s: float
    stability_margin: float
    stability_margin_rad_s: float
    closed_loop_poles: tuple[complex, ...]
    closed_loop_stable: bool
    method: str
    neutral_poles: tuple[complex, ...] = ()

    @property
    def upper_gain_margin_db(self) -> float:
        """Smallest positive gain margin [dB] (``inf`` if none): the allowed gain increase.

        For a closed loop that is stable at nominal gain the closed loop stays stable for
        every gain factor in ``(10**(lower/20), 10**(upper/20))``: a pole can only reach
        the imaginary axis at ``j omega`` where ``k L(j omega) = -1``, i.e. at a phase
        crossover with ``k = 1 / |L|``.
        """
        pos = [g.db for g in self.gain_margins if g.db > 0.0]
        return min(pos) if pos else math.inf

    @property
    def lower_gain_margin_db(self) -> float:
        """Negative gain margin closest to 0 dB [dB] (``-inf`` if none): the allowed
        gain reduction (the "aerodynamic" margin of an unstable vehicle)."""
        neg = [g.db for g in self.gain_margins if g.db < 0.0]
        return max(neg) if neg else -math.inf

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (strict JSON: non-finite floats become ``None``, complex
        numbers ``[re, im]``)."""
        return {
            "method": self.method,
            "gain_margins": [
                {"db": _json_float(g.db), "rad_s": _json_float(g.rad_s)} for g in self.gain_margins
            ],
            "phase_margins": [
                {"deg": _json_float(p.deg), "rad_s": _json_float(p.rad_s)}
                for p in self.phase_margins
            ],
            "phase_margin_deg": _json_float(self.phase_margin_deg),
            "phase_margin_rad_s": _json_float(self.phase_margin_rad_s),
            "worst_gain_margin_db": _json_float(self.worst_gain_margin_db),
            "worst_gain_margin_rad_s": _json_float(self.worst_gain_margin_rad_s),
            "upper_gain_margin_db": _json_float(self.upper_gain_margin_db),
            "lower_gain_margin_db": _json_float(self.lower_gain_margin_db),
            "stability_margin": _json_float(self.stability_margin),
            "stability_margin_rad_s": _json_float(self.stability_margin_rad_s),
            "closed_loop_poles": [
                [_json_float(p.real), _json_float(p.imag)] for p in self.closed_loop_poles
            ],
            "closed_loop_stable": bool(self.closed_loop_stable),
            "neutral_poles": [[_json_float(p.real), _json_float(p.imag)]
                              for p in self.neutral_poles],
            **readable_margins(self),
        }


def readable_margins(m: LoopMargins) -> dict[str, Any]:
    """The margins of ``m`` in the readable convention (module docstring): positive
    numbers with their direction and frequency, JSON-able (``None`` for none).

    Parameters
    ----------
    m : LoopMargins
        Margins of one loop.

    Returns
    -------
    dict
        ``gain_increase_margin_db``, ``gain_increase_rad_s``, ``gain_reduction_margin_db``,
        ``gain_reduction_rad_s``, ``phase_margin_abs_deg``, ``phase_margin_direction``
        (``"lag"`` / ``"lead"``), ``phase_margin_crossover_rad_s``.
    """
    up = [g for g in m.gain_margins if g.db > 0.0]
    down = [g for g in m.gain_margins if g.db < 0.0]
    inc = min(up, key=lambda g: g.db) if up else None
    red = max(down, key=lambda g: g.db) if down else None
    pm = min(m.phase_margins, key=lambda p: abs(p.deg)) if m.phase_margins else None
    return {
        "gain_increase_margin_db": None if inc is None else _json_float(inc.db),
        "gain_increase_rad_s": None if inc is None else _json_float(inc.rad_s),
        "gain_reduction_margin_db": None if red is None else _json_float(-red.db),
        "gain_reduction_rad_s": None if red is None else _json_float(red.rad_s),
        "phase_margin_abs_deg": None if pm is None else _json_float(abs(pm.deg)),
        "phase_margin_direction": None if pm is None else ("lag" if pm.deg >= 0.0 else "lead"),
        "phase_margin_crossover_rad_s": None if pm is None else _json_float(pm.rad_s),
    }


def margins_text(m: LoopMargins) -> str:
    """One line of readable margins: ``gain +9.1 dB (increase, 6.1 rad/s) / -19.6 dB
    (reduction, 0.58 rad/s), phase 38.1 deg (lag, 1.2 rad/s)``.

    Parameters
    ----------
    m : LoopMargins
        Margins of one loop.
    """
    r = readable_margins(m)
    parts = []
    if r["gain_increase_margin_db"] is not None:
        parts.append(f"increase {r['gain_increase_margin_db']:.2f} dB at "
                     f"{r['gain_increase_rad_s']:.3g} rad/s")
    if r["gain_reduction_margin_db"] is not None:
        parts.append(f"reduction {r['gain_reduction_margin_db']:.2f} dB at "
                     f"{r['gain_reduction_rad_s']:.3g} rad/s")
    gain = "gain margins " + (", ".join(parts) if parts else "none")
    if r["phase_margin_abs_deg"] is None:
        return gain + "; phase margin none (|L| never crosses 1)"
    return (gain + f"; phase margin {r['phase_margin_abs_deg']:.1f} deg "
            f"({r['phase_margin_direction']}) at {r['phase_margin_crossover_rad_s']:.3g} rad/s")


@dataclass(frozen=True)
class DiskMargin:
    """Disk margin of a SISO loop (Seiler, Packard and Gahinet 2020, "An Introduction to
    Disk Margins", IEEE Control Systems 40(5)).

    The loop tolerates every multiplicative variation ``f`` in the disk ``D(alpha, skew)``
    (real axis from ``gamma_min`` to ``gamma_max``) inserted at the loop break, gain and
    phase varying together.

    Attributes
    ----------
    alpha : float
        Disk margin ``1 / max_w |S + (skew - 1)/2|`` [-]; 0 when the nominal closed loop is
        unstable (no disk is tolerated), ``inf`` for no limit.
    skew : float
        Skew ``sigma`` of the disk [-] (0: balanced, ``(S - T)/2``).
    gain_increase_db, gain_reduction_db : float
        ``20 log10 gamma_max`` and ``-20 log10 gamma_min`` [dB], both positive (``inf``
        when the disk reaches 0 or infinity).
    phase_deg : float
        Phase variation the disk allows at unit gain [deg] (``2 atan(alpha/2)`` balanced).
    rad_s : float
        Frequency of the critical ``max |S + (skew - 1)/2|`` [rad/s].
    closed_loop_stable : bool
        The nominal closed loop's stability (the disk margin presumes it).
    """

    alpha: float
    skew: float
    gain_increase_db: float
    gain_reduction_db: float
    phase_deg: float
    rad_s: float
    closed_loop_stable: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (non-finite floats become ``None``)."""
        return {"alpha": _json_float(self.alpha), "skew": self.skew,
                "gain_increase_db": _json_float(self.gain_increase_db),
                "gain_reduction_db": _json_float(self.gain_reduction_db),
                "phase_deg": _json_float(self.phase_deg), "rad_s": _json_float(self.rad_s),
                "closed_loop_stable": bool(self.closed_loop_stable)}


def disk_gain_phase(alpha: float, skew: float = 0.0) -> tuple[float, float, float]:
    """Gain range and phase of the disk ``D(alpha, skew)`` (Seiler et al. 2020, Eqs. for
    ``gamma_min``, ``gamma_max`` and the phase at unit gain).

    ``gamma_min = (1 - alpha (1 - skew)/2) / (1 + alpha (1 + skew)/2)``,
    ``gamma_max = (1 + alpha (1 - skew)/2) / (1 - alpha (1 + skew)/2)``,
    ``cos(phi) = (1 + gamma_min gamma_max) / (gamma_min + gamma_max)``.

    Parameters
    ----------
    alpha : float
        Disk size [-] (>= 0).
    skew : float, optional
        Disk skew sigma [-] (default 0, balanced).

    Returns
    -------
    gain_increase_db, gain_reduction_db, phase_deg : float
        Positive dB numbers (``inf`` when the disk reaches infinity or 0 or beyond) and
        the phase [deg] (90 when ``gamma_max`` is infinite).
    """
    a, sg = float(alpha), float(skew)
    if not math.isfinite(a):
        return math.inf, math.inf, 90.0
    gmin = (1.0 - 0.5 * a * (1.0 - sg)) / (1.0 + 0.5 * a * (1.0 + sg))
    den = 1.0 - 0.5 * a * (1.0 + sg)
    gmax = (1.0 + 0.5 * a * (1.0 - sg)) / den if den > 0.0 else math.inf
    inc = 20.0 * math.log10(gmax) if math.isfinite(gmax) else math.inf
    red = -20.0 * math.log10(gmin) if gmin > 0.0 else math.inf
    if not math.isfinite(gmax):
        phase = 90.0
    else:
        c = (1.0 + gmin * gmax) / (gmin + gmax)
        phase = math.degrees(math.acos(c)) if abs(c) < 1.0 else math.inf
    return inc, red, phase


@dataclass(frozen=True)
class GainPeak:
    """Largest gain in a frequency band.

    Attributes
    ----------
    db : float
        ``max 20 log10 |L(j omega)|`` in the band [dB].
    rad_s : float
        Where it is [rad/s].
    """

    db: float
    rad_s: float


@dataclass(frozen=True)
class StepMetrics:
    """Unit-step metrics of a closed loop (from :func:`control.step_info`).

    Attributes
    ----------
    rise_time_s : float
        10 % to 90 % rise time [s].
    overshoot_pct : float
        Peak overshoot above the final value [%].
    settling_time_s : float
        Time after which the response stays within 2 % of the final value [s]; ``nan`` if
        it has not settled by the end of the simulation.
    peak : float
        Peak ``|y|`` [output units].
    peak_time_s : float
        Time of the peak [s].
    steady_state : float
        Final value used for the metrics (the DC gain of the closed loop).
    """

    rise_time_s: float
    overshoot_pct: float
    settling_time_s: float
    peak: float
    peak_time_s: float
    steady_state: float


# --------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------


def _json_float(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _sample_time(L: control.LTI) -> float:
    """Sample time [s] of a discrete system, 0.0 for a continuous one."""
    dt = L.dt
    if dt is None or dt is False or dt == 0:
        return 0.0
    if dt is True:
        raise ValueError("a discrete-time loop needs a numeric sample time (dt=True given)")
    return float(dt)


def _nyquist_rad_s(L: control.LTI) -> float:
    """Nyquist frequency ``pi / dt`` [rad/s] of a discrete system, ``inf`` if continuous."""
    dt = _sample_time(L)
    return math.pi / dt if dt > 0.0 else math.inf


def _check_siso(L: control.LTI) -> None:
    """SISO continuous, or SISO discrete with a numeric sample time."""
    if not isinstance(L, control.LTI):
        raise TypeError(f"L must be a python-control LTI system, got {type(L).__name__}")
    if L.ninputs != 1 or L.noutputs != 1:
        raise ValueError(f"L must be SISO, got {L.noutputs}x{L.ninputs}")
    _sample_time(L)


def _check_siso_ct(L: control.LTI) -> None:
    if not isinstance(L, control.LTI):
        raise TypeError(f"L must be a python-control LTI system, got {type(L).__name__}")
    if L.ninputs != 1 or L.noutputs != 1:
        raise ValueError(f"L must be SISO, got {L.noutputs}x{L.ninputs}")
    if not L.isctime():
        raise ValueError("L must be a continuous-time system")


def _response(L: control.LTI) -> Callable[[Any], Any]:
    """Vectorised exact evaluation ``s -> L(s)`` (complex).

    A state space is evaluated as ``C (sI - A)^-1 B + D`` with one batched LU solve per
    chunk of frequencies (numpy's stacked ``solve``): the same arithmetic as
    python-control's per-frequency loop, about 50 times faster on the dense grids here.
    A discrete system (sample time ``dt``) is evaluated at ``z = exp(s dt)``: the returned
    function still takes the Laplace variable ``s`` (so ``ev(1j * omega)`` is the
    frequency response on the unit circle).
    """
    return _responses(L)[0]


#: A response with a bound on its error: ``s -> (L(s), bound)``, ``bound`` a first-order
#: bound on the relative error of ``L(s)`` (:func:`_schur_response`).
BoundedResponse = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def _responses(L: control.LTI) -> tuple[Callable[[Any], Any], BoundedResponse | None]:
    """:func:`_response`'s evaluation and, for a state space whose modal form is refused,
    a cheaper evaluation with an error bound for the dense grid (:func:`_grid_response`);
    None for the others (their grid evaluation is already cheap)."""
    dt = _sample_time(L)
    ev_z, bounded_z = _response_z(L)
    if dt > 0.0:

        def ev_discrete(s: Any) -> Any:
            return ev_z(np.exp(np.asarray(s, dtype=complex) * dt))

        if bounded_z is None:
            return ev_discrete, None

        def bounded_discrete(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return bounded_z(np.exp(np.asarray(s, dtype=complex) * dt))

        return ev_discrete, bounded_discrete
    return ev_z, bounded_z


def _response_z(L: control.LTI) -> tuple[Callable[[Any], Any], BoundedResponse | None]:
    """``x -> C (x I - A)^-1 B + D`` (``x`` is ``s`` or ``z``), batched, and for the
    direct solve its bounded Schur evaluation (see :func:`_responses`)."""
    if not isinstance(L, control.StateSpace) or L.nstates == 0:
        def ev_generic(s: Any) -> Any:
            return L(s, warn_infinite=False)

        return ev_generic, None
    A = np.asarray(L.A, dtype=float)
    B = np.asarray(L.B, dtype=float)[:, 0]
    C = np.asarray(L.C, dtype=float)[0]
    D = complex(np.asarray(L.D, dtype=float)[0, 0])
    n = A.shape[0]
    eye = np.eye(n)
    modal = _modal_response(A, B, C, D)
    if modal is not None:
        return modal, None

    Bc = B.astype(complex)

    def ev(s: Any) -> Any:
        if np.ndim(s) == 0:  # one frequency (brentq): a plain solve, no batching overhead
            with np.errstate(all="ignore"):
                try:
                    return complex(C @ np.linalg.solve(complex(s) * eye - A, Bc) + D)
                except np.linalg.LinAlgError:
                    return complex(L(complex(s), warn_infinite=False))
        s_arr = np.atleast_1d(np.asarray(s, dtype=complex))
        out = np.empty(s_arr.shape, dtype=complex)
        flat_s, flat_out = s_arr.ravel(), out.reshape(-1)
        for k in range(0, flat_s.size, 2048):
            sk = flat_s[k : k + 2048]
            M = sk[:, None, None] * eye[None] - A[None]
            with np.errstate(all="ignore"):
                try:
                    x = np.linalg.solve(M, np.broadcast_to(B, (sk.size, n))[..., None])[..., 0]
                    flat_out[k : k + 2048] = x @ C + D
                except np.linalg.LinAlgError:  # s on a pole: evaluate one by one
                    flat_out[k : k + 2048] = [L(v, warn_infinite=False) for v in sk]
        return out if np.ndim(s) else out[0]

    return ev, _schur_response(A, B, C, D)


def _schur_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: complex
                    ) -> BoundedResponse | None:
    """``x -> (C (x I - A)^-1 B + D, bound)`` from the complex Schur form of the balanced
    ``A`` (computed once), or None when it cannot be computed.

    ``A`` is balanced by a diagonal similarity of powers of 2 (exact: LAPACK's
    ``gebal``), ``A_b = Z T Z^H``, so that ``L(x) = c (x I - T)^-1 b + D`` with
    ``b = Z^H D^-1 B``, ``c = C D Z``: a back substitution a frequency, O(n^2) and
    vectorised over the frequencies, instead of an LU solve (whose call, not its
    arithmetic, cost 15-70 ms a loop on the dense grids of the small defective loops).
    The orthogonal reduction does not keep the structure that makes the LU solve of
    ``x I - A`` accurate near a (nearly) defective pole, so each value comes with a
    first-order bound on its relative error: ``L`` of ``A_b + E`` moves by
    ``c (x I - T)^-1 E (x I - T)^-1 b``, at most ``||E|| ||u|| ||y|| / |L|`` with
    ``u = c (x I - T)^-1`` (a forward substitution), ``y = (x I - T)^-1 b`` and
    ``||E|| <= 100 n eps ||A_b||_F``, a hundredfold margin over the backward error of
    the Schur reduction and the triangular solves (Golub and Van Loan, 4th ed., 7.5.6 and
    3.1). Near the roll loop's double pole at ``z = 1`` the bound grows as the error does
    (like ``eps / |z - 1|^2``); :func:`_grid_response` evaluates by the LU solve every
    point at which the bound could change what the margins read from the grid.
    """
    n = A.shape[0]
    if n == 0 or not np.all(np.isfinite(A)):
        return None
    try:
        Ab, (scale, _) = matrix_balance(A, permute=False, separate=True)
        T, Z = schur(Ab, output="complex")
    except (np.linalg.LinAlgError, ValueError):
        return None
    b = Z.conj().T @ (B / scale).astype(complex)
    c = (C * scale).astype(complex) @ Z
    diag = np.diagonal(T).copy()
    upper = [T[i, i + 1:].copy() for i in range(n)]  # row i right of the diagonal
    left = [T[:j, j].copy() for j in range(n)]  # column j above the diagonal
    e_norm = 100.0 * n * np.finfo(float).eps * float(np.linalg.norm(Ab))

    def bounded(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, dtype=complex).reshape(-1)
        y = np.zeros((n, x.size), dtype=complex)
        u = np.zeros((n, x.size), dtype=complex)
        with np.errstate(all="ignore"):
            for i in range(n - 1, -1, -1):  # (x I - T) y = b
                y[i] = (b[i] + upper[i] @ y[i + 1:]) / (x - diag[i])
            for j in range(n):  # u (x I - T) = c
                u[j] = (c[j] + left[j] @ u[:j]) / (x - diag[j])
            val = c @ y + D
            bound = (e_norm * np.sqrt(np.sum(np.abs(u) ** 2, axis=0))
                     * np.sqrt(np.sum(np.abs(y) ** 2, axis=0)) / np.abs(val))
        return val, bound

    return bounded


def _modal_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: complex
                    ) -> Callable[[Any], Any] | None:
    """``x -> sum_i r_i / (x - lambda_i) + D`` from the eigen-decomposition of ``A``
    (residues ``r = (C V) * (V^-1 B)``), or None when ``A`` is not safely diagonalisable.

    O(n) per frequency instead of an LU solve; accepted only when the eigenvector matrix
    is well conditioned (``cond(V) < 1e6``) and the modal form reproduces the direct solve
    to ``1e-10`` (relative) at probe points spread over the root magnitudes.
    """
    n = A.shape[0]
    if n == 0 or not np.all(np.isfinite(A)):
        return None
    try:
        lam, V = np.linalg.eig(A)
        if np.linalg.cond(V) > 1e6:
            return None
        r = (C @ V) * np.linalg.solve(V, B.astype(complex))
    except np.linalg.LinAlgError:
        return None
    mags = np.abs(lam)
    lo, hi = max(float(mags.min()), 1e-3), max(float(mags.max()), 1.0)
    probe = np.geomspace(0.37 * lo, 3.1 * hi, 9) * np.exp(0.3j)
    probe = np.concatenate([probe, 1j * probe.real])
    Bc = B.astype(complex)
    with np.errstate(all="ignore"):
        try:  # the 18 probe solves stacked (each LAPACK's zgesv of one right-hand side)
            xs = np.linalg.solve(probe[:, None, None] * np.eye(n)[None] - A[None],
                                 np.broadcast_to(Bc, (probe.size, n))[..., None])[..., 0]
        except np.linalg.LinAlgError:  # a probe on a pole: no safe modal form
            return None
        direct = np.array([C @ x + D for x in xs])
        fast = (r[None, :] / (probe[:, None] - lam[None, :])).sum(axis=1) + D
    scale = np.maximum(np.abs(direct), 1e-300)
    if not np.all(np.abs(fast - direct) <= 1e-10 * scale + 1e-14 * float(np.abs(r).sum())):
        return None

    def ev(s: Any) -> Any:
        s_arr = np.asarray(s, dtype=complex)
        with np.errstate(all="ignore"):
            out = (r / (s_arr[..., None] - lam)).sum(axis=-1) + D
        return out if np.ndim(s) else complex(out)

    return ev


def loop_response(L: control.LTI, omega_rad_s: np.ndarray) -> np.ndarray:
    """``L(j omega)`` of a SISO continuous system on a frequency vector [rad/s] (exact,
    batched; see :func:`_response`).

    Parameters
    ----------
    L : control.LTI
        SISO continuous-time loop transfer.
    omega_rad_s : numpy.ndarray
        Frequencies [rad/s].
    """
    return np.asarray(_response(L)(1j * np.asarray(omega_rad_s, dtype=float)))


def _s_plane_roots(sys: control.LTI) -> np.ndarray:
    """Poles and zeros of ``sys`` in the s plane [rad/s]: a discrete system's ``z`` roots
    mapped by ``s = ln(z) / dt`` (roots at ``z = 0`` dropped)."""
    roots = np.concatenate([np.atleast_1d(sys.poles()), np.atleast_1d(sys.zeros())]
                           ).astype(complex)
    dt = _sample_time(sys)
    if dt > 0.0:
        roots = roots[np.abs(roots) > 1e-12]
        roots = np.log(roots) / dt
    return roots


def _resonances_of(roots_of: Sequence[np.ndarray], zeta_max: float
                   ) -> list[tuple[float, float]]:
    """(natural frequency [rad/s], damping ratio) of every lightly damped complex root of
    each system (one per conjugate pair), from each system's s-plane poles and zeros
    (:func:`_s_plane_roots`)."""
    out: list[tuple[float, float]] = []
    for roots in roots_of:
        for r in roots:
            wn = abs(r)
            if wn == 0.0 or not np.isfinite(wn) or r.imag <= 0.0:
                continue
            zeta = -r.real / wn
            if abs(zeta) < zeta_max:
                out.append((float(wn), float(zeta)))
    return out


def _root_magnitudes(roots_of: Sequence[np.ndarray]) -> np.ndarray:
    mags = []
    for roots in roots_of:
        m = np.abs(roots)
        mags.append(m[np.isfinite(m) & (m > 0.0)])
    return np.concatenate(mags) if mags else np.array([])


def _wrap_deg(x: np.ndarray | float) -> np.ndarray:
    """Wrap angles [deg] to ``(-180, 180]``."""
    x = np.asarray(x, dtype=float)
    return x - 360.0 * np.ceil((x - 180.0) / 360.0)


def _sign_change_roots(
    fun: Callable[[float], float], w: np.ndarray, values: np.ndarray
) -> list[float]:
    """Roots of ``fun`` bracketed by sign changes of ``values = fun(w)`` on the grid,
    polished with brentq, plus grid points where ``values`` is exactly 0."""
    sgn = np.sign(values)
    roots: list[float] = [float(x) for x in w[sgn == 0.0]]
    idx = np.nonzero(sgn[:-1] * sgn[1:] < 0.0)[0]
    for i in idx:
        a, b = float(w[i]), float(w[i + 1])
        roots.append(float(brentq(fun, a, b, xtol=1e-14 * b, rtol=4 * np.finfo(float).eps)))
    return sorted(roots)


def _pick_min_abs(values: Sequence[float], freqs: Sequence[float]) -> tuple[float, float]:
    if not values:
        return math.inf, math.nan
    i = int(np.argmin(np.abs(values)))
    return float(values[i]), float(freqs[i])


def _closed_loop(L: control.LTI, neutral_rate_per_s: float
                 ) -> tuple[tuple[complex, ...], RootStability]:
    """Closed-loop poles, the fastest-growing first, and their stability (the one decision
    of :func:`flexlv.control.stability.classify_roots`: a neutral pole is not unstable)."""
    poles = np.atleast_1d(control.feedback(L, 1).poles()).astype(complex)
    dt = _sample_time(L)
    poles = poles[np.argsort(-growth_rates(poles, dt), kind="stable")]
    return tuple(complex(p) for p in poles), classify_roots(poles, dt, neutral_rate_per_s)


# --------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------


def frequency_grid(
    systems: control.LTI | Sequence[control.LTI] | float | None = None,
    wmin: float | None = None,
    wmax: float | None = None,
    *,
    n: int = DEFAULT_N,
    resonances: Iterable[tuple[float, float]] = (),
    zeta_max: float = 0.3,
    half_width: float = 5.0,
    n_resonance: int = 800,
) -> np.ndarray:
    """Dense log-spaced frequency grid, refined around lightly damped poles and zeros.

    Parameters
    ----------
    systems : LTI or sequence of LTI or float, optional
        Systems whose lightly damped poles *and* zeros (``|zeta| < zeta_max``) get a
        refined band, and whose pole/zero magnitudes widen the default range.  A number
        here is read as ``wmin`` (and the next argument as ``wmax``), so
        ``frequency_grid(1e-2, 1e2, resonances=[(27.0, 0.015)])`` works without a system.
        A discrete system's roots are mapped to the s plane (``ln(z) / dt``).
    wmin, wmax : float, optional
        Grid ends [rad/s].  Default: ``1e-3`` and ``1e3``, widened to two decades below /
        above the smallest / largest nonzero pole or zero magnitude of ``systems``; capped
        just below the Nyquist frequency ``pi / dt`` of a discrete system.
    n : int
        Number of log-spaced points of the base grid (default 20000).
    resonances : iterable of (float, float)
        Extra ``(natural frequency [rad/s], damping ratio [-])`` pairs to refine around.
    zeta_max : float
        Poles/zeros with ``|zeta|`` below this are refined [-].
    half_width : float
        Refined band is ``wn * (1 +/- half_width * max(|zeta|, 1e-4))`` (default
        ``+/- 5 zeta wn``).
    n_resonance : int
        Points added linearly in each band (even, so an undamped pole's own frequency is
        not sampled).

    Returns
    -------
    ndarray
        Sorted, unique, strictly positive frequencies [rad/s].
    """
    if isinstance(systems, int | float):  # frequency_grid(wmin, wmax, ...)
        if wmax is not None:
            raise TypeError("frequency_grid(wmin, wmax): too many positional frequencies")
        systems, wmin, wmax = None, float(systems), wmin
    if systems is None:
        sys_list: list[control.LTI] = []
    elif isinstance(systems, control.LTI):
        sys_list = [systems]
    else:
        sys_list = list(systems)
    # each system's poles and zeros once (its zeros are a generalised eigenvalue problem,
    # the costliest step of the grid): for the range and for the refined bands
    roots_of = [_s_plane_roots(s) for s in sys_list]
    mags = _root_magnitudes(roots_of)
    nyquist = min([_nyquist_rad_s(s) for s in sys_list], default=math.inf)
    if wmin is None:
        wmin = DEFAULT_WMIN if mags.size == 0 else min(DEFAULT_WMIN, 1e-2 * float(mags.min()))
    if wmax is None:
        wmax = DEFAULT_WMAX if mags.size == 0 else max(DEFAULT_WMAX, 1e2 * float(mags.max()))
    if math.isfinite(nyquist):  # a discrete system: the unit circle ends at pi / dt
        wmax = min(wmax, nyquist * (1.0 - 1e-9))
    if not 0.0 < wmin < wmax:
        raise ValueError(f"need 0 < wmin < wmax, got wmin={wmin}, wmax={wmax}")
    if n < 2:
        raise ValueError(f"n must be >= 2, got {n}")
    parts = [np.geomspace(wmin, wmax, n)]
    n_res = max(2, n_resonance + (n_resonance % 2))
    for wn, zeta in [*_resonances_of(roots_of, zeta_max), *resonances]:
        hw = half_width * max(abs(zeta), 1e-4) * wn
        lo, hi = max(wn - hw, wmin), min(wn + hw, wmax)
        if lo < hi:
            parts.append(np.linspace(lo, hi, n_res))
    return np.unique(np.concatenate(parts))


@checked_arguments
def loop_margins(
    L: control.LTI,
    omega: np.ndarray | None = None,
    *,
    include_dc: bool = True,
    neutral_rate_per_s: float = NEUTRAL_GROWTH_RATE_PER_S,
) -> LoopMargins:
    """Every gain and phase margin of a SISO loop, by grid bracketing and brentq.

    Parameters
    ----------
    L : control.TransferFunction or control.StateSpace
        SISO open loop, closed with unity negative feedback: continuous, or discrete with
        a numeric sample time ``dt`` (evaluated at ``z = exp(j omega dt)``, frequencies
        below ``pi / dt``; a closed-loop pole unstable when ``ln|z| / dt`` exceeds the
        neutral tolerance).
    omega : ndarray, optional
        Frequencies on which crossings are bracketed [rad/s]; default
        ``frequency_grid(L)``.  A crossing between two grid points with no sign change in
        between (two crossings in one interval) is missed, hence the dense default.
    include_dc : bool
        Report a phase crossover at ``omega = 0`` when ``L`` has no pole at the origin and
        ``L(0) < 0`` (the Nyquist plot starts on the negative real axis; scaling the gain
        by ``1/|L(0)|`` puts a closed-loop pole at ``s = 0``).
    neutral_rate_per_s : float
        Growth-rate tolerance [1/s] of a neutral closed-loop pole (see
        :mod:`flexlv.control.stability`).

    Returns
    -------
    LoopMargins
        ``method == "grid+brentq"``.

    Notes
    -----
    Phase crossovers are the roots of ``sin(arg L) = Im L / |L|`` with ``Re L < 0``:
    no phase unwrapping is involved, so the many phase wraps of a lightly damped bending
    mode cannot shift the result by 360 deg.  Gain crossovers are the roots of
    ``log |L|``.  Crossings above ``omega[-1]`` or below ``omega[0]`` are not found.
    """
    return _loop_margins(L, omega, include_dc, neutral_rate_per_s)[0]


def _grid_response(ev: Callable[[Any], Any], bounded: BoundedResponse, s: np.ndarray
                   ) -> np.ndarray:
    """The response on the grid as the margins read it, the bounded evaluation where its
    bound cannot change what they read and ``ev``'s LU solve elsewhere.

    The margins read four things off the grid: the signs of ``sin(arg L)`` and of
    ``log |L|`` (which intervals hold a crossing), the grid minimum of ``|1 + L|`` and
    the maximum of ``|1 / (1 + L) - 1/2|`` (the balanced disk; where the polish starts,
    and its value when the polish finds none smaller). A point is evaluated by the LU
    solve when its bound exceeds 1e-6, or when that error could reach zero for the first
    two (``|sin(arg L)|`` or ``|log |L||`` within four times the bound; each moves by at
    most about the relative error), or could make it the extremum of the others (the
    first-order errors ``|L| b`` and ``|L| b / |1 + L|^2``). Every value the margins use
    is then the LU solve's, computed as the full grid's would compute it (the same stacked
    LAPACK solve a point; tests/control/test_margins.py compares the margins with the LU
    grid's), so the margins are the same bits as with the LU solve on the whole grid.
    """
    resp, rel = bounded(s)
    with np.errstate(all="ignore"):
        mag = np.abs(resp)
        sin_phase = np.where(mag > 0.0, resp.imag / mag, 0.0)
        err = mag * rel
        d = np.abs(1.0 + resp)
        disk = np.abs(1.0 / (1.0 + resp) - 0.5)
        disk_err = err / d**2
        exact = (~np.isfinite(resp) | ~(rel <= 1e-6) | (np.abs(sin_phase) <= 4.0 * rel)
                 | (np.abs(np.log(mag)) <= 4.0 * rel)
                 | (d - err <= np.nanmin(d + err))
                 | (disk + disk_err >= np.nanmax(disk - disk_err)))
    exact |= ~np.isfinite(sin_phase) | ~np.isfinite(d) | ~np.isfinite(disk)
    if np.any(exact):
        resp = resp.copy()
        resp[exact] = ev(s[exact])
    return resp


def _loop_margins(L: control.LTI, omega: np.ndarray | None, include_dc: bool,
                  neutral_rate_per_s: float
                  ) -> tuple[LoopMargins, Any, np.ndarray, np.ndarray]:
    _check_siso(L)
    ev, bounded = _responses(L)
    w = frequency_grid(L) if omega is None else np.unique(np.asarray(omega, dtype=float))
    w = w[(w > 0.0) & (w < _nyquist_rad_s(L))]
    if w.size < 2:
        raise ValueError("omega needs at least two positive frequencies (below Nyquist)")
    resp = ev(1j * w) if bounded is None else _grid_response(ev, bounded, 1j * w)
    mag = np.abs(resp)

    # Phase crossovers: sin(arg L) = 0 with Re L < 0.
    def sin_phase(x: float) -> float:
        r = ev(1j * x)
        return float(r.imag / abs(r)) if abs(r) > 0.0 else 0.0

    with np.errstate(invalid="ignore", divide="ignore"):
        s_vals = np.where(mag > 0.0, resp.imag / mag, 0.0)
    gms: list[GainMargin] = []
    if include_dc:
        poles = np.atleast_1d(L.poles())
        if _sample_time(L) > 0.0:  # an integrator is a pole at z = 1
            poles = poles - 1.0
        if not np.any(np.abs(poles) <= 1e-12 * max(1.0, float(np.max(np.abs(poles))))):
            l0 = complex(ev(0.0))
            if np.isfinite(l0) and l0.real < 0.0:
                gms.append(GainMargin(db=float(-20.0 * np.log10(abs(l0))), rad_s=0.0))
    for x in _sign_change_roots(sin_phase, w, s_vals):
        r = complex(ev(1j * x))
        if r.real < 0.0 and abs(r.imag) <= 1e-6 * abs(r):
            with np.errstate(divide="ignore"):
                gms.append(GainMargin(db=float(-20.0 * np.log10(abs(r))), rad_s=x))

    # Gain crossovers: log|L| = 0.
    def log_mag(x: float) -> float:
        return float(np.log(abs(ev(1j * x))))

    with np.errstate(divide="ignore"):
        lm = np.log(mag)
    pms = []
    for x in _sign_change_roots(log_mag, w, lm):
        r = complex(ev(1j * x))
        pms.append(PhaseMargin(deg=float(_wrap_deg(180.0 + np.degrees(np.angle(r)))), rad_s=x))

    # Stability margin: min |1 + L|, refined between the grid neighbours of the minimum.
    d = np.abs(1.0 + resp)
    i = int(np.argmin(d))
    lo, hi = w[max(i - 1, 0)], w[min(i + 1, w.size - 1)]
    sm, wsm = float(d[i]), float(w[i])
    if hi > lo:
        res = minimize_scalar(
            lambda x: float(abs(1.0 + ev(1j * x))),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-12 * hi},
        )
        if res.fun < sm:
            sm, wsm = float(res.fun), float(res.x)

    return (_assemble(L, gms, pms, sm, wsm, neutral_rate_per_s, "grid+brentq"), ev, w, resp)


def _assemble(
    L: control.LTI,
    gms: list[GainMargin],
    pms: list[PhaseMargin],
    sm: float,
    wsm: float,
    neutral_rate_per_s: float,
    method: str,
) -> LoopMargins:
    gms = sorted(gms, key=lambda g: g.rad_s)
    pms = sorted(pms, key=lambda p: p.rad_s)
    pm, wpm = _pick_min_abs([p.deg for p in pms], [p.rad_s for p in pms])
    gm, wgm = _pick_min_abs([g.db for g in gms], [g.rad_s for g in gms])
    poles, stability = _closed_loop(L, neutral_rate_per_s)
    return LoopMargins(
        gain_margins=tuple(gms),
        phase_margins=tuple(pms),
        phase_margin_deg=pm,
        phase_margin_rad_s=wpm,
        worst_gain_margin_db=gm,
        worst_gain_margin_rad_s=wgm,
        stability_margin=sm,
        stability_margin_rad_s=wsm,
        closed_loop_poles=poles,
        closed_loop_stable=stability.stable,
        method=method,
        neutral_poles=stability.neutral_roots,
    )


@checked_arguments
def disk_margin(L: control.LTI, omega: np.ndarray | None = None, *, skew: float = 0.0,
                neutral_rate_per_s: float = NEUTRAL_GROWTH_RATE_PER_S) -> DiskMargin:
    """Disk margin of a SISO loop broken where ``L`` is, by grid and polish (the same exact
    response and refined grid as :func:`loop_margins`).

    ``alpha = 1 / max_w |S(jw) + (skew - 1)/2|`` with ``S = 1 / (1 + L)`` (Seiler, Packard
    and Gahinet 2020): the largest disk of simultaneous gain and phase variations the
    closed loop tolerates. The maximum is bracketed on the grid and polished with a
    bounded scalar search between the neighbours of the sampled maximum. The disk margin
    presumes a stable nominal closed loop: for an unstable one ``alpha = 0``.

    Parameters
    ----------
    L : control.TransferFunction or control.StateSpace
        SISO open loop, negative feedback; continuous, or discrete with a numeric sample
        time (evaluated on the unit circle below the Nyquist frequency).
    omega : ndarray, optional
        Frequencies [rad/s]; default :func:`frequency_grid` of ``L``.
    skew : float, optional
        Skew sigma of the disk [-] (default 0: balanced; 1: ``S``; -1: ``T``).
    neutral_rate_per_s : float, optional
        Growth-rate tolerance [1/s] of a neutral closed-loop pole (see
        :mod:`flexlv.control.stability`).

    Returns
    -------
    DiskMargin
        The margin, its gain range and phase and the critical frequency.
    """
    _check_siso(L)
    stable = _closed_loop(L, neutral_rate_per_s)[1].stable
    ev = _response(L)
    w = frequency_grid(L) if omega is None else np.unique(np.asarray(omega, dtype=float))
    w = w[(w > 0.0) & (w < _nyquist_rad_s(L))]
    return _disk(ev, w, ev(1j * w), stable, skew, _sample_time(L))


def _disk(ev: Callable[[Any], Any], w: np.ndarray, resp: np.ndarray, stable: bool,
          skew: float, dt: float) -> DiskMargin:
    """:func:`disk_margin` from the response ``resp = L(j w)`` already on the grid."""
    if not stable:
        return DiskMargin(0.0, float(skew), 0.0, 0.0, 0.0, math.nan, False)
    shift = 0.5 * (float(skew) - 1.0)

    def size(x: np.ndarray | float) -> np.ndarray | float:
        with np.errstate(all="ignore"):
            return np.abs(1.0 / (1.0 + ev(1j * np.asarray(x, dtype=float))) + shift)

    with np.errstate(all="ignore"):
        vals = np.abs(1.0 / (1.0 + resp) + shift)
    i = int(np.nanargmax(vals))
    peak, wpk = float(vals[i]), float(w[i])
    lo, hi = w[max(i - 1, 0)], w[min(i + 1, w.size - 1)]
    if hi > lo:
        res = minimize_scalar(lambda x: -float(size(x)), bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-12 * hi})
        if -res.fun > peak:
            peak, wpk = float(-res.fun), float(res.x)
    with np.errstate(all="ignore"):
        s0 = complex(1.0 / (1.0 + complex(ev(0.0))) + shift)
    if np.isfinite(s0) and abs(s0) > peak:  # the largest |S + shift| at DC
        peak, wpk = abs(s0), 0.0
    del dt
    alpha = 1.0 / peak if peak > 0.0 else math.inf
    inc, red, ph = disk_gain_phase(alpha, skew)
    return DiskMargin(alpha=alpha, skew=float(skew), gain_increase_db=inc,
                      gain_reduction_db=red, phase_deg=ph, rad_s=wpk, closed_loop_stable=True)


def loop_and_disk_margins(L: control.LTI, omega: np.ndarray | None = None
                          ) -> tuple[LoopMargins, DiskMargin]:
    """:func:`loop_margins` and the balanced :func:`disk_margin` of ``L`` from one
    evaluation of its response on the grid (the along-trajectory loops use it).

    Parameters
    ----------
    L : control.LTI
        SISO open loop (continuous or discrete), negative feedback.
    omega : ndarray, optional
        Frequencies [rad/s]; default :func:`frequency_grid` of ``L``.
    """
    m, ev, w, resp = _loop_margins(L, omega, True, NEUTRAL_GROWTH_RATE_PER_S)
    return m, _disk(ev, w, resp, m.closed_loop_stable, 0.0, _sample_time(L))


def peak_gain(
    L: control.LTI, center_rad_s: float, half_width_ratio: float = 0.2, *, n: int = 4001
) -> GainPeak:
    """Largest ``20 log10 |L(j omega)|`` in ``center * (1 +/- half_width_ratio)``.

    Parameters
    ----------
    L : control.TransferFunction or control.StateSpace
        SISO system (typically the open loop), continuous or discrete (band capped below
        its Nyquist frequency).
    center_rad_s : float
        Band centre, e.g. a bending frequency [rad/s].
    half_width_ratio : float
        Relative half width of the band, ``0 < ratio < 1`` [-].
    n : int
        Log-spaced points in the band (plus refinement around lightly damped poles).

    Returns
    -------
    GainPeak
        The maximum [dB] and its frequency [rad/s], polished by a bounded scalar search
        between the grid neighbours of the sampled maximum.
    """
    _check_siso(L)
    if center_rad_s <= 0.0 or not 0.0 < half_width_ratio < 1.0:
        raise ValueError("need center_rad_s > 0 and 0 < half_width_ratio < 1")
    ev = _response(L)
    lo, hi = center_rad_s * (1.0 - half_width_ratio), center_rad_s * (1.0 + half_width_ratio)
    hi = min(hi, _nyquist_rad_s(L) * (1.0 - 1e-9))
    if not lo < hi:
        raise ValueError(f"band below {center_rad_s:g} rad/s lies beyond the Nyquist frequency")
    w = frequency_grid(L, lo, hi, n=n)
    mag = np.abs(ev(1j * w))
    i = int(np.argmax(mag))
    best_m, best_w = float(mag[i]), float(w[i])
    a, b = w[max(i - 1, 0)], w[min(i + 1, w.size - 1)]
    if b > a:
        res = minimize_scalar(
            lambda x: -float(abs(ev(1j * x))),
            bounds=(a, b),
            method="bounded",
            options={"xatol": 1e-12 * b},
        )
        if -res.fun > best_m:
            best_m, best_w = float(-res.fun), float(res.x)
    with np.errstate(divide="ignore"):
        return GainPeak(db=float(20.0 * np.log10(best_m)), rad_s=best_w)


def peak_gain_db(L: control.LTI, center_rad_s: float, half_width_ratio: float = 0.2) -> float:
    """Largest ``20 log10 |L(j omega)|`` [dB] in ``center * (1 +/- half_width_ratio)``.

    The "bending peak attenuation" check: a gain-stabilised bending mode peaks below
    0 dB in the open loop (acceptance typically ``<= -6 dB``).  See :func:`peak_gain` for
    the parameters and for the peak frequency.

    Parameters
    ----------
    L : control.LTI
        SISO continuous-time loop transfer.
    center_rad_s : float
        Centre frequency of the band [rad/s].
    half_width_ratio : float, optional
        Relative half-width of the band [-] (default 0.2).
    """
    return peak_gain(L, center_rad_s, half_width_ratio).db


def closed_loop_step(
    T_closed: control.LTI, t_final: float = 10.0, n: int = 2001
) -> tuple[np.ndarray, np.ndarray, StepMetrics]:
    """Unit-step response of a closed loop and its metrics.

    Parameters
    ----------
    T_closed : control.TransferFunction or control.StateSpace
        Continuous-time SISO closed loop (e.g. ``control.feedback(L, 1)`` or the
        reference-to-attitude transfer function).
    t_final : float
        End of the simulation [s].
    n : int
        Number of time samples.

    Returns
    -------
    t : ndarray (n,)
        Time [s].
    y : ndarray (n,)
        Response to a unit step [output units].
    metrics : StepMetrics
        From :func:`control.step_info` on ``(t, y)`` with the DC gain as final value,
        2 % settling band and 10-90 % rise.  All ``nan`` when the closed loop is not
        asymptotically stable (no final value).
    """
    _check_siso_ct(T_closed)
    t = np.linspace(0.0, float(t_final), int(n))
    resp = control.step_response(T_closed, timepts=t)
    y = np.asarray(resp.outputs, dtype=float).reshape(-1)
    poles = np.atleast_1d(T_closed.poles())
    rtol = DEFAULT_STABILITY_RTOL
    if not np.all(poles.real < -rtol * np.maximum(np.abs(poles), 1.0)):
        nan = math.nan
        return t, y, StepMetrics(nan, nan, nan, nan, nan, nan)
    yss = float(np.real(control.dcgain(T_closed)))
    info = control.step_info(
        y, timepts=t, final_output=yss, SettlingTimeThreshold=0.02, RiseTimeLimits=(0.1, 0.9)
    )
    return (
        t,
        y,
        StepMetrics(
            rise_time_s=float(info["RiseTime"]),
            overshoot_pct=float(info["Overshoot"]),
            settling_time_s=float(info["SettlingTime"]),
            peak=float(info["Peak"]),
            peak_time_s=float(info["PeakTime"]),
            steady_state=yss,
        ),
    )
