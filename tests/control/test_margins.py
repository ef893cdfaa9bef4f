"""Stability margins (flexlv.control.margins) against hand-derived references and
against python-control's ``stability_margins``.

Every reference value is derived in the comment next to it.  Conventions: unity negative
feedback, ``GM [dB] = -20 log10 |L(j w_pc)|`` at a phase crossover, ``PM [deg] = 180 +
arg L(j w_gc)`` at a gain crossover.
"""

from __future__ import annotations

import json
import math

import control
import numpy as np
import pytest
from scipy import optimize

from flexlv.control.margins import (
    LoopMargins,
    closed_loop_step,
    frequency_grid,
    loop_margins,
    loop_response,
    peak_gain,
    peak_gain_db,
)
from margin_oracles import nyquist_encirclements, python_control_margins

s = control.tf("s")

# Launch-vehicle-like rigid loop (short-period pitch of an aerodynamically unstable body):
# plant theta/delta = M_d / (s^2 - a), a > 0 the aerodynamic divergence [1/s^2],
# M_d the control moment [rad/s^2 per rad]; second-order actuator; PID controller.
A_AERO, M_D = 0.17, 1.0
KP, KD, KI = 2.0, 2.0, 0.5
W_ACT, Z_ACT = 20.0, 0.7
G_RIGID = M_D / (s**2 - A_AERO)
ACTUATOR = W_ACT**2 / (s**2 + 2 * Z_ACT * W_ACT * s + W_ACT**2)
PID = KP + KD * s + KI / s


def bending(gain: float, w: float, zeta: float) -> control.TransferFunction:
    """Bending-mode contribution to the sensed attitude, ``gain / (s^2 + 2 zeta w s + w^2)``."""
    return gain / (s**2 + 2 * zeta * w * s + w**2)


def flexible_loop(g1: float, g2: float) -> control.TransferFunction:
    """Rigid loop plus two bending modes at 27 and 73 rad/s, zeta = 0.015 each."""
    return PID * (G_RIGID + bending(g1, 27.0, 0.015) + bending(g2, 73.0, 0.015)) * ACTUATOR


def scaled_poles(L: control.LTI, db: float) -> np.ndarray:
    """Closed-loop poles of the loop with its gain changed by ``db`` [dB]."""
    return np.asarray(control.feedback(10 ** (db / 20) * L, 1).poles(), dtype=complex)


def assert_definitions_hold(L: control.LTI, m: LoopMargins, tol: float = 1e-8) -> None:
    """Each reported crossing satisfies its definition on the exact response."""
    for g in m.gain_margins:
        r = complex(L(1j * g.rad_s))
        assert r.real < 0.0
        assert abs(r.imag) <= tol * abs(r)  # arg L = -180 deg mod 360
        assert g.db == pytest.approx(-20 * math.log10(abs(r)), abs=1e-9)
    for p in m.phase_margins:
        r = complex(L(1j * p.rad_s))
        assert abs(r) == pytest.approx(1.0, abs=tol)
        x = 180.0 + math.degrees(np.angle(r))
        assert p.deg == pytest.approx(x - 360.0 * math.ceil((x - 180.0) / 360.0), abs=1e-9)
        assert -180.0 < p.deg <= 180.0


def unmatched(a: list[float], b: list[float], rtol: float = 1e-6) -> list[float]:
    """Frequencies of ``a`` with no counterpart in ``b``."""
    return [x for x in a if not any(abs(x - y) <= rtol * max(x, 1e-12) for y in b)]


# --------------------------------------------------------------------------------------
# Classic stable loop
# --------------------------------------------------------------------------------------


def test_classic_type1_loop_matches_hand_derivation_and_python_control() -> None:
    # L = 4 / (s (s+1) (s+2))  (Ogata, Modern Control Engineering, ch. 7 style example).
    # Phase crossover: -90 - atan w - atan(w/2) = -180  <=>  w * w/2 = 1  ->  w = sqrt 2.
    # |L(j sqrt2)| = 4 / (sqrt2 sqrt3 sqrt6) = 2/3  ->  GM = 20 log10 1.5 = 3.5218 dB.
    # Gain crossover: w^2 (w^2+1)(w^2+4) = 16 -> x^3 + 5x^2 + 4x - 16 = 0 with x = w^2;
    # PM = 90 - atan w - atan(w/2).
    L = 4 / (s * (s + 1) * (s + 2))
    x = [r.real for r in np.roots([1, 5, 4, -16]) if abs(r.imag) < 1e-12 and r.real > 0]
    w_gc = math.sqrt(x[0])
    pm_ref = 90 - math.degrees(math.atan(w_gc) + math.atan(w_gc / 2))
    for m in (loop_margins(L), python_control_margins(L)):
        assert len(m.gain_margins) == 1 and len(m.phase_margins) == 1
        assert m.gain_margins[0].rad_s == pytest.approx(math.sqrt(2), rel=1e-10)
        assert m.worst_gain_margin_db == pytest.approx(20 * math.log10(1.5), abs=1e-9)
        assert m.phase_margins[0].rad_s == pytest.approx(w_gc, rel=1e-10)
        assert m.phase_margin_deg == pytest.approx(pm_ref, abs=1e-8)  # 11.425 deg
        # Routh on s^3 + 3 s^2 + 2 s + 4: 3*2 > 4 -> stable.
        assert m.closed_loop_stable
    m = loop_margins(L)
    assert_definitions_hold(L, m)
    # The gain margin is the definition: k = 1.5 gives s^3 + 3s^2 + 2s + 6 =
    # (s + 3)(s^2 + 2), poles at +/- j sqrt 2 exactly.
    p = scaled_poles(L, m.worst_gain_margin_db)
    assert np.min(np.abs(p - 1j * math.sqrt(2))) < 1e-9
    assert not loop_margins(1.5 * L).closed_loop_stable
    # Nyquist: P = 0 (the origin pole is indented around), no encirclement.
    ny = nyquist_encirclements(L)
    assert (ny.encirclements, ny.open_loop_rhp_poles, ny.closed_loop_rhp_poles) == (0, 0, 0)
    assert ny.stable


# --------------------------------------------------------------------------------------
# Conditionally stable launch-vehicle loops (RHP pole)
# --------------------------------------------------------------------------------------


def test_pd_loop_has_dc_phase_crossover_with_negative_gain_margin() -> None:
    # L = (Kp + Kd s) M_d / (s^2 - a).  Closed loop: s^2 + Kd M_d s + (Kp M_d - a),
    # Kd M_d = 2 > 0 and Kp M_d - a = 1.83 > 0 -> stable.
    # arg L(jw) = -180 + atan(Kd w / Kp): the plot leaves the negative real axis at w = 0
    # (L(0) = -Kp M_d / a) and never returns -> one phase crossover, at DC, with
    # GM = -20 log10(Kp M_d / a) = 20 log10(a / (Kp M_d)) = -21.41 dB (gain may drop to
    # Kp M_d = a, where the closed loop has a pole at s = 0).
    # Gain crossover: M_d^2 (Kp^2 + Kd^2 w^2) = (w^2 + a)^2, a quadratic in w^2;
    # PM = atan(Kd w / Kp).
    L = (KP + KD * s) * G_RIGID
    gm_ref = 20 * math.log10(A_AERO / (KP * M_D))
    x = max(np.roots([1, 2 * A_AERO - (KD * M_D) ** 2, A_AERO**2 - (KP * M_D) ** 2]).real)
    w_gc = math.sqrt(x)
    for m in (loop_margins(L), python_control_margins(L)):
        assert len(m.gain_margins) == 1
        assert m.gain_margins[0].rad_s == 0.0
        assert m.gain_margins[0].db == pytest.approx(gm_ref, abs=1e-9)
        assert m.lower_gain_margin_db == pytest.approx(gm_ref, abs=1e-9)
        assert m.upper_gain_margin_db == math.inf
        assert m.phase_margins[0].rad_s == pytest.approx(w_gc, rel=1e-10)
        assert m.phase_margin_deg == pytest.approx(math.degrees(math.atan(KD * w_gc / KP)))
        assert m.closed_loop_stable
    p = scaled_poles(L, gm_ref)
    assert np.min(np.abs(p)) < 1e-9  # pole at the origin at the margin
    ny = nyquist_encirclements(L)
    assert (ny.encirclements, ny.open_loop_rhp_poles, ny.closed_loop_rhp_poles) == (-1, 1, 0)


def _poly_at_jw(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Real and imaginary parts of p(jw) as polynomials in w (highest power first)."""
    n = len(c) - 1
    z = np.asarray(c, dtype=complex) * (1j) ** np.arange(n, -1, -1)
    return z.real, z.imag


def phase_crossovers_by_polynomial_roots(L: control.TransferFunction) -> list[float]:
    """Second, independent method: w > 0 with Im(N(jw) conj D(jw)) = 0 and Re(...) < 0."""
    nr, ni = _poly_at_jw(L.num[0][0])
    dr, di = _poly_at_jw(L.den[0][0])
    im = np.polysub(np.polymul(ni, dr), np.polymul(nr, di))
    re = np.polyadd(np.polymul(nr, dr), np.polymul(ni, di))
    w = [r.real for r in np.roots(im) if abs(r.imag) <= 1e-9 * abs(r) and r.real > 1e-9]
    return sorted(x for x in w if np.polyval(re, x) < 0)


def test_conditionally_stable_pid_loop_margins_and_their_meaning() -> None:
    # L = (Kp + Kd s + Ki/s) M_d/(s^2 - a) * w_a^2/(s^2 + 2 z_a w_a s + w_a^2).
    # M_d/(s^2-a) has phase -180 deg at every w > 0 (s^2 - a = -(w^2 + a) < 0), so
    # arg L = -180 + arg(Ki - Kd w^2 + j Kp w) - 90 - arg(actuator): it starts at -270 (the
    # integrator), rises through -180 near w = sqrt(Ki/Kd) = 0.5 rad/s with |L| > 1 (the
    # aerodynamic margin, a gain *reduction*) and falls back through -180 at high
    # frequency from the actuator lag (the rigid-body margin, a gain increase).
    # Reference frequencies: real roots of the polynomial Im(N conj D)(w) (numpy.roots).
    L = PID * G_RIGID * ACTUATOR
    w_ref = phase_crossovers_by_polynomial_roots(L)
    assert len(w_ref) == 2
    m = loop_margins(L)
    assert [g.rad_s for g in m.gain_margins] == pytest.approx(w_ref, rel=1e-9)
    lo, hi = m.gain_margins
    assert lo.db < 0.0 < hi.db
    assert m.lower_gain_margin_db == lo.db and m.upper_gain_margin_db == hi.db
    assert m.worst_gain_margin_db == lo.db  # -13.18 dB vs +22.30 dB, sign kept
    # GM = -20 log10 |L(j w_pc)| at the polynomial-root crossovers (derived, not pasted)
    ref_db = [-20.0 * math.log10(abs(complex(L(1j * w)))) for w in w_ref]
    assert [lo.db, hi.db] == pytest.approx(ref_db, abs=1e-9)
    assert m.closed_loop_stable
    assert_definitions_hold(L, m)
    # Definition of a gain margin: changing the gain by it puts a closed-loop pole at
    # +/- j w_pc; just inside the interval the loop is stable, just outside it is not.
    for g in m.gain_margins:
        p = scaled_poles(L, g.db)
        assert np.min(np.abs(p - 1j * g.rad_s)) < 1e-7 * g.rad_s
    inside, outside = 0.05, 0.05
    assert loop_margins(10 ** ((lo.db + inside) / 20) * L).closed_loop_stable
    assert not loop_margins(10 ** ((lo.db - outside) / 20) * L).closed_loop_stable
    assert loop_margins(10 ** ((hi.db - inside) / 20) * L).closed_loop_stable
    assert not loop_margins(10 ** ((hi.db + outside) / 20) * L).closed_loop_stable
    # python-control agrees on this low-order loop.
    pc = python_control_margins(L)
    assert [g.rad_s for g in pc.gain_margins] == pytest.approx(w_ref, rel=1e-9)
    assert [g.db for g in pc.gain_margins] == pytest.approx([g.db for g in m.gain_margins])
    assert pc.phase_margin_deg == pytest.approx(m.phase_margin_deg, abs=1e-8)  # 54.2 deg
    # Nyquist: one RHP open-loop pole, one counter-clockwise encirclement -> Z = 0.
    ny = nyquist_encirclements(L)
    assert (ny.encirclements, ny.open_loop_rhp_poles, ny.closed_loop_rhp_poles) == (-1, 1, 0)
    # Same loop as a state-space model: same answer.
    ms = loop_margins(control.ss(L))
    assert [g.db for g in ms.gain_margins] == pytest.approx([g.db for g in m.gain_margins])
    assert ms.phase_margin_deg == pytest.approx(m.phase_margin_deg, abs=1e-8)
    assert ms.closed_loop_stable


# --------------------------------------------------------------------------------------
# Lightly damped bending modes
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("g1", "g2", "n_rhp_closed"),
    [
        # Gain-stabilised: bending peaks -8.8 dB (27 rad/s) and -23.3 dB (73 rad/s).
        (0.3, 1.0, 0),
        # Mode 1 peaks at +11 dB with the wrong phase: 2 closed-loop RHP poles.
        (3.0, 10.0, 2),
    ],
)
def test_flexible_loop_all_margins_vs_python_control_and_nyquist(
    g1: float, g2: float, n_rhp_closed: int
) -> None:
    # Reference: the definitions, checked on the exact response at every reported
    # frequency (assert_definitions_hold), and python-control's polynomial-root method.
    # Observed with python-control 0.10.2 for this 9th-order loop: no disagreement, all
    # crossings (6 phase crossovers in the stable case, several phase wraps near 27 and
    # 73 rad/s) agree to < 1e-9 relative.
    L = flexible_loop(g1, g2)
    m = loop_margins(L)
    pc = python_control_margins(L)
    assert_definitions_hold(L, m)
    assert_definitions_hold(L, pc, tol=1e-6)
    assert [g.rad_s for g in pc.gain_margins] == pytest.approx(
        [g.rad_s for g in m.gain_margins], rel=1e-8
    )
    assert [g.db for g in pc.gain_margins] == pytest.approx(
        [g.db for g in m.gain_margins], abs=1e-7
    )
    assert [p.rad_s for p in pc.phase_margins] == pytest.approx(
        [p.rad_s for p in m.phase_margins], rel=1e-8
    )
    assert [p.deg for p in pc.phase_margins] == pytest.approx(
        [p.deg for p in m.phase_margins], abs=1e-6
    )
    # The crossings do not depend on the grid: a 5x denser grid finds the same ones.
    dense = loop_margins(L, omega=frequency_grid(L, n=100_000, n_resonance=4000))
    assert [g.rad_s for g in dense.gain_margins] == pytest.approx(
        [g.rad_s for g in m.gain_margins], rel=1e-10
    )
    # Closed-loop stability: poles vs the Nyquist count (P = 1, the aerodynamic pole).
    n_rhp_poles = int(np.sum(np.real(m.closed_loop_poles) > 0))
    assert n_rhp_poles == n_rhp_closed
    assert m.closed_loop_stable == (n_rhp_closed == 0)
    ny = nyquist_encirclements(L)
    assert ny.open_loop_rhp_poles == 1
    assert ny.closed_loop_rhp_poles == n_rhp_closed
    assert ny.stable == m.closed_loop_stable
    if n_rhp_closed == 0:
        assert m.lower_gain_margin_db < 0.0 < m.upper_gain_margin_db
        # Bending-peak attenuation (gain stabilisation): both peaks below -6 dB (-8.84 and
        # -23.28 dB). Reference: the band's maximum of |L(jw)| sampled every 1e-5 relative
        # (each lightly damped peak, zeta >= 0.01, is 2e-2 wide relative) and polished by
        # a bounded scalar search: 1e-6 dB.
        for centre in (27.0, 73.0):
            band = centre * np.linspace(0.8, 1.2, 40001)
            mag = np.abs(L(1j * band))
            k = int(np.argmax(mag))
            best = optimize.minimize_scalar(
                lambda w: -abs(complex(L(1j * w))), bounds=(band[max(k - 1, 0)],
                                                           band[min(k + 1, band.size - 1)]),
                method="bounded", options={"xatol": 1e-10})
            assert peak_gain_db(L, centre) == pytest.approx(20 * np.log10(-best.fun),
                                                            abs=1e-6)
        assert max(peak_gain_db(L, 27.0), peak_gain_db(L, 73.0)) <= -6.0


def test_elliptic_filter_zero_on_the_axis_is_no_phase_crossover() -> None:
    # The paper's elliptic filter G_E = 0.69201 (s^2 + 760.8) / ((s + 5.237)(s^2 + 4.545 s
    # + 100.5)), normalised to unit DC gain, has a transmission zero ON the imaginary axis
    # at w0 = sqrt(760.8) = 27.58 rad/s.  There L(j w0) = 0: the Nyquist plot passes
    # through the origin, where 1 + k L = 1 for every finite k, so it is not a phase
    # crossover (no finite gain change destabilises the loop there).
    # Observed bug, python-control 0.10.2: stability_margins(returnall=True) reports a
    # phase crossover at w0 with gm ~ 288.5 dB (1/|L| of a round-off-sized |L|), because
    # it keeps every real root of Im L(jw) = 0 with Re L <= 0, and at a zero Re L is a
    # round-off sign.  loop_margins rejects it (sin(arg L) jumps there, it is not a root).
    GE = 0.69201 * (s**2 + 760.8) / ((s + 5.237) * (s**2 + 4.545 * s + 100.5))
    GE = GE / control.dcgain(GE)
    w0 = math.sqrt(760.8)
    L = flexible_loop(3.0, 10.0) * GE
    m = loop_margins(L)
    pc = python_control_margins(L)
    assert_definitions_hold(L, m)
    assert all(abs(g.rad_s - w0) > 1e-3 for g in m.gain_margins)
    mine = [g.rad_s for g in m.gain_margins]
    theirs = [g.rad_s for g in pc.gain_margins]
    assert unmatched(mine, theirs) == []
    extra = [g for g in pc.gain_margins if g.rad_s in unmatched(theirs, mine)]
    for g in extra:  # whatever python-control adds is the zero on the axis
        assert g.rad_s == pytest.approx(w0, rel=1e-9)
        assert g.db > 200.0
    # The filter gain-stabilises the modes (peaks ~ -42 and -45 dB): stable.
    assert m.closed_loop_stable
    assert nyquist_encirclements(L).stable
    assert peak_gain_db(L, 27.0, 0.1) < -40.0


def test_high_order_very_lightly_damped_loop_python_control_misplaces_crossings() -> None:
    # Stress case: 21st-order loop, six modes (zeta down to 1.9e-4, three modes within
    # 78-83 rad/s) and two lightly damped notch filters.  Reference: the definitions,
    # checked on the exact response (|L| = 1 at every gain crossover, arg L = -180 deg at
    # every phase crossover), and the closed-loop poles vs the Nyquist count.
    # Observed bug, python-control 0.10.2: the gain crossovers it finds as roots of the
    # degree-42 polynomial |N|^2 - |D|^2 are wrong near 80-82 rad/s: it reports
    # w = 80.537, 80.734 and 81.472 rad/s, where |L| = 0.918, 0.521 and 0.996; the true
    # crossovers are 80.576, 80.690 and 81.478 rad/s, so its phase margins there are off
    # by ~2 and ~7 deg.  (Its phase crossovers for this loop are right.)
    modes = [
        (1.937, 268.43, 0.02788),
        (-66.772, 82.98, 0.00019),
        (-30.98, 78.05, 0.0133),
        (184.097, 68.27, 0.0038),
        (51.936, 57.04, 0.01135),
        (-1.85, 80.68, 0.00055),
    ]
    Gf = G_RIGID
    for g, w, z in modes:
        Gf = Gf + bending(g, w, z)
    F = 1
    for wn in (64.91, 146.8):
        F = F * (s**2 + 2 * 0.005 * wn * s + wn**2) / (s**2 + 2 * 0.5 * wn * s + wn**2)
    L = PID * Gf * ACTUATOR * F
    m = loop_margins(L)
    assert_definitions_hold(L, m, tol=1e-7)
    # none missed: the number of crossings on a uniform 2e-4-rad/s grid over 50-300 rad/s
    # (the closest pair, 80.576 / 80.690 rad/s, is 570 points apart; the sharpest mode,
    # zeta 1.9e-4 at 83 rad/s, 150 points across its half-power band) and a dense log
    # grid elsewhere (11 gain crossovers and 6 phase crossovers)
    w = np.concatenate([np.logspace(-2, np.log10(50.0), 200_000, endpoint=False),
                        np.arange(50.0, 300.0, 2e-4), np.logspace(np.log10(300.0), 4, 20_000)])
    h = np.asarray(L(1j * w)).ravel()
    n_gc = int(np.sum(np.diff(np.sign(np.abs(h) - 1.0)) != 0))
    flips = np.flatnonzero(np.diff(np.sign(h.imag)) != 0)
    n_pc = int(np.sum((h.real[flips] + h.real[flips + 1]) < 0.0))
    assert len(m.phase_margins) == n_gc and len(m.gain_margins) == n_pc
    pc = python_control_margins(L)
    theirs = [p.rad_s for p in pc.phase_margins]
    for w in unmatched(theirs, [p.rad_s for p in m.phase_margins], rtol=1e-5):
        # every python-control gain crossover we do not confirm fails the definition
        assert abs(abs(complex(L(1j * w))) - 1.0) > 1e-3
    ny = nyquist_encirclements(L)
    n_rhp = int(np.sum(np.real(m.closed_loop_poles) > 0))
    # closed-loop RHP poles: roots of num + den of L (unity feedback), counted directly
    num, den = np.asarray(L.num[0][0], float), np.asarray(L.den[0][0], float)
    n_roots = int(np.sum(np.roots(np.polyadd(num, den)).real > 0.0))
    assert ny.closed_loop_rhp_poles == n_rhp == n_roots
    assert not m.closed_loop_stable and not ny.stable


# --------------------------------------------------------------------------------------
# Nyquist count, small cases
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("L", "n_ccw", "p", "z"),
    [
        # K/(s - 1): closed loop s - 1 + K.  K = 2: stable, the plot circles -1 once
        # counter-clockwise (N = -1, P = 1, Z = 0).  K = 0.5: Z = 1.
        (2 / (s - 1), 1, 1, 0),
        (0.5 / (s - 1), 0, 1, 1),
        # 2/(s^2 (s + 5)): s^3 + 5 s^2 + 2, a missing s term -> 2 RHP roots (Routh).
        (2 / (s**2 * (s + 5)), -2, 0, 2),
        # 2 (s + 0.5)/(s^2 (s + 5)): s^3 + 5 s^2 + 2 s + 1, Routh 5*2 > 1 -> stable.
        (2 * (s + 0.5) / (s**2 * (s + 5)), 0, 0, 0),
        # -2 (s - 3)/(s + 1): closed loop -s + 7 -> pole at +7.
        (-2 * (s - 3) / (s + 1), -1, 0, 1),
    ],
)
def test_nyquist_count_small_cases(L: control.LTI, n_ccw: int, p: int, z: int) -> None:
    ny = nyquist_encirclements(L)
    assert ny.encirclements == -n_ccw
    assert ny.open_loop_rhp_poles == p
    assert ny.closed_loop_rhp_poles == z
    assert ny.stable == (z == 0) == loop_margins(L).closed_loop_stable


# --------------------------------------------------------------------------------------
# Peak gain, grid, step response, serialisation
# --------------------------------------------------------------------------------------


def test_peak_gain_of_second_order_resonance() -> None:
    # G = wn^2/(s^2 + 2 zeta wn s + wn^2): resonant peak Mr = 1/(2 zeta sqrt(1 - zeta^2))
    # relative to the static gain, at wr = wn sqrt(1 - 2 zeta^2) (Ogata, sec. 7-2).
    zeta, wn = 0.015, 27.0
    G = wn**2 / (s**2 + 2 * zeta * wn * s + wn**2)
    mr_db = -20 * math.log10(2 * zeta * math.sqrt(1 - zeta**2))  # 30.46 dB
    pk = peak_gain(G, wn)
    assert pk.db == pytest.approx(mr_db, abs=1e-9)
    assert pk.rad_s == pytest.approx(wn * math.sqrt(1 - 2 * zeta**2), rel=1e-7)
    # A gain k scales the peak by 20 log10 k: 0.01 -> 30.46 - 40 = -9.54 dB.
    assert peak_gain_db(0.01 * G, wn) == pytest.approx(mr_db - 40.0, abs=1e-9)
    # The band matters: a band that excludes the resonance sees its skirt only.
    assert peak_gain_db(G, 2 * wn, 0.2) < 0.0


def test_frequency_grid_density_and_refinement() -> None:
    L = flexible_loop(0.3, 1.0)
    w = frequency_grid(L)
    assert w.size >= 20000 and np.all(np.diff(w) > 0)
    assert w[0] <= 1e-3 and w[-1] >= 1e3
    for wn, zeta in ((27.0, 0.015), (73.0, 0.015)):
        band = w[np.abs(w - wn) <= 5 * zeta * wn]
        assert band.size >= 800  # vs ~ 3 points of the 20000-point log grid alone
    # Without a system: the ends and the explicit resonances.
    w2 = frequency_grid(1e-2, 1e2, resonances=[(27.0, 0.015)])
    assert w2[0] == pytest.approx(1e-2) and w2[-1] == pytest.approx(1e2)
    assert np.sum(np.abs(w2 - 27.0) <= 5 * 0.015 * 27.0) >= 800


def test_closed_loop_step_second_order_metrics() -> None:
    # T = wn^2/(s^2 + 2 zeta wn s + wn^2), zeta = 0.5, wn = 1 (Ogata, sec. 5-3):
    # overshoot = 100 exp(-pi zeta / sqrt(1 - zeta^2)) = 16.30 %, peak time
    # pi / (wn sqrt(1 - zeta^2)) = 3.628 s, 2 % settling below the envelope bound
    # -ln(0.02 sqrt(1 - zeta^2)) / (zeta wn) = 8.11 s.
    zeta, wn = 0.5, 1.0
    T = wn**2 / (s**2 + 2 * zeta * wn * s + wn**2)
    t, y, metrics = closed_loop_step(T, t_final=20.0, n=4001)
    assert t.shape == y.shape == (4001,)
    assert metrics.overshoot_pct == pytest.approx(
        100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), abs=1e-3
    )
    assert metrics.peak_time_s == pytest.approx(math.pi / math.sqrt(1 - zeta**2), abs=5e-3)
    assert 5.0 < metrics.settling_time_s < -math.log(0.02 * math.sqrt(1 - zeta**2)) / zeta
    assert 1.0 < metrics.rise_time_s < 2.0
    assert metrics.steady_state == pytest.approx(1.0)
    # Launch-vehicle loop: closed loop of the conditionally stable PID loop settles.
    t, y, mlv = closed_loop_step(control.feedback(PID * G_RIGID * ACTUATOR, 1), t_final=30.0)
    assert mlv.steady_state == pytest.approx(1.0)  # integral action
    assert abs(y[-1] - 1.0) < 0.02
    # An unstable closed loop has no metrics.
    _, _, bad = closed_loop_step(control.feedback(flexible_loop(3.0, 10.0), 1), t_final=1.0)
    assert math.isnan(bad.overshoot_pct)


def test_to_dict_is_strict_json() -> None:
    m = loop_margins((KP + KD * s) * G_RIGID)  # upper margin inf, DC crossover
    d = m.to_dict()
    text = json.dumps(d, allow_nan=False)
    back = json.loads(text)
    assert back["upper_gain_margin_db"] is None
    assert back["gain_margins"][0]["rad_s"] == 0.0
    assert back["closed_loop_stable"] is True
    poles = [complex(re, im) for re, im in back["closed_loop_poles"]]
    assert poles == pytest.approx(list(m.closed_loop_poles))


def test_batched_response_equals_python_control_evaluation() -> None:
    # the batched LU evaluation behind loop_margins is the same arithmetic as
    # python-control's per-frequency C (sI - A)^-1 B + D: agreement to 1e-10 relative on a
    # loop with two lightly damped modes, a lag and an integrator
    from flexlv.control.margins import loop_response

    L = control.ss(control.tf([2.0, 1.0], [1.0, 0.0])
                   * control.tf([700.0], [1.0, 0.8, 727.6])
                   * control.tf([5000.0], [1.0, 2.1, 5275.0])
                   * control.tf([1.0], [0.1, 1.0]))
    w = np.logspace(-2, 3, 500)
    ref = np.array([complex(L(1j * x)) for x in w])
    np.testing.assert_allclose(loop_response(L, w), ref, rtol=1e-10)


@pytest.mark.filterwarnings("ignore:stability_margins")
def test_discrete_loop_margins_match_python_control_and_the_unit_circle() -> None:
    # L(z) = ZOH of 2 / (s (s + 1)) at dt = 0.1 s: python-control's discrete margins (on the
    # unit circle) and the closed-loop |z| < 1 test at the gain margin's edges.
    dt = 0.1
    L = control.c2d(control.ss(control.tf([2.0], [1.0, 1.0, 0.0])), dt, "zoh")
    m = loop_margins(L)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(L)
    assert m.closed_loop_stable
    assert m.upper_gain_margin_db == pytest.approx(20 * np.log10(gm), rel=1e-6)
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-4)
    assert m.phase_margin_rad_s == pytest.approx(wgc, rel=1e-6)
    assert all(g.rad_s < np.pi / dt for g in m.gain_margins)
    k = 10 ** (m.upper_gain_margin_db / 20)
    assert loop_margins(L * (0.99 * k)).closed_loop_stable
    assert not loop_margins(L * (1.01 * k)).closed_loop_stable
    w = frequency_grid(L)
    assert w.max() < np.pi / dt
    np.testing.assert_allclose(loop_response(L, [1.0]), L(np.exp(1j * dt)), rtol=1e-12)


def _defective_loops() -> list[control.StateSpace]:
    """Small loops whose modal form the response refuses (eigenvector matrix cond > 1e6):
    a discrete roll-like loop (a double integrator behind a servo and a hold, a PID law by
    Tustin whose integral adds a third pole at z = 1; cond 2e18, stable, gain margins
    -17.7 / +28.8 dB, phase margin 42.6 deg) and a continuous loop with a double
    integrator and a stiff, lightly damped mode."""
    dt = 0.01
    servo = control.ss(control.tf([2500.0], [1.0, 70.0, 2500.0]))
    plant = control.c2d(control.series(servo, control.ss(control.tf([0.8], [1.0, 0.0, 0.0]))),
                        dt, "zoh")
    pid = control.c2d(control.ss(control.tf([1.5 + 2.0 * 0.02, 2.0 + 0.3 * 0.02, 0.3],
                                            [0.02, 1.0, 0.0])), dt, "tustin")
    continuous = control.ss(control.tf([3.0, 1.0], [1.0, 0.0, 0.0])
                            * control.tf([4.0e6], [1.0, 30.0, 4.0e6])
                            * control.tf([1.0], [0.02, 1.0]))
    return [control.series(pid, plant), continuous]


def test_defective_loops_margins_equal_the_lu_grid_bit_for_bit(monkeypatch) -> None:
    # The dense grid of a loop with no safe modal form is evaluated from the Schur form
    # with an error bound, and by the LU solve only where the bound could change a sign,
    # the stability margin's minimum or the disk's maximum (flexlv.control.margins,
    # _grid_response). The margins must be the very same numbers as with the LU solve on
    # every grid point (the evaluation before docs/decisions.md #91): compared with
    # the Schur path switched off.
    from flexlv.control import margins as margins_module

    used = []
    schur = margins_module._schur_response

    def counting(*args):
        used.append(1)
        return schur(*args)

    monkeypatch.setattr(margins_module, "_schur_response", counting)
    fast = []
    for L in _defective_loops():
        grid = frequency_grid(L, n=3000)
        fast.append(margins_module.loop_and_disk_margins(L, grid))
    assert len(used) == 2  # both loops took the Schur path
    monkeypatch.setattr(margins_module, "_schur_response", lambda *args: None)
    for L, (m, dk) in zip(_defective_loops(), fast, strict=True):
        m_lu, dk_lu = margins_module.loop_and_disk_margins(L, frequency_grid(L, n=3000))
        assert m == m_lu and dk == dk_lu
        assert m.phase_margins  # crossings were found and compared
    assert fast[0][0].gain_margins and fast[0][0].closed_loop_stable
