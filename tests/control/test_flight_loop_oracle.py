"""The flight loop's margins against a loop assembled in this test (issue 30, item 2).

Only the frozen-time linear models (``flexlv.linearize_trajectory``: plant A, B, C, D from
gimbal angle to measured attitude and rate) and the filter sections the flight computer
runs (``vehicle.flight_computer(filter).filter_sos``, what flies) come from flexlv; the
rest is built here from the vehicle file (read with tomllib) and the textbook:

* the servo ``wn^2 / (s^2 + 2 zeta wn s + wn^2)`` from ``[actuator]``, in series before
  the plant (``scipy.signal.tf2ss``);
* servo and plant under the zero-order hold, exactly: ``scipy.signal.cont2discrete(...,
  method="zoh")`` (Franklin, Powell & Workman, Digital Control of Dynamic Systems, 3rd
  ed., 4.3: ``Phi = e^{A T}``, ``Gamma = int_0^T e^{A s} ds B``), at the flight-computer
  period ``T = 1 / flight_computer_rate_hz``, the command applied at the sample the
  sensors are read (flexlv's computation delay is 0, src/flexlv/core/flight_computer.py);
* the law of src/flexlv/core/flight_computer.py, per channel: ``v = F(z) [k_att (e + k_int
  I) - k_rate omega_m]`` with ``e = theta_ref - theta_m`` and the trapezoidal (Tustin)
  integral ``I_k = I_(k-1) + T/2 (e_k + e_(k-1))``, i.e. ``I(z) = T/2 (z + 1)/(z - 1)
  E(z)``; the gains from ``[control.pitch_yaw]`` (deg per rad, linear in the schedule's
  time, held beyond), checked against the flight computer's own table;
* the loop broken at the command, negative feedback (docs/theory.md, "Margin
  conventions"): ``L(z) = F(z) [K_theta(z) P_theta(z) + k_rate P_q(z)]``, ``K_theta(z) =
  k_att (1 + k_int T/2 (z + 1)/(z - 1))``, on the unit circle ``z = e^{j w T}``.

Margins from a dense grid on the unit circle, 0 < w < pi / T: a phase crossover where
``Im L`` changes sign with ``Re L < 0`` on both sides (so that ``L`` passing through the
origin, at a filter zero on the circle, is not one), a gain crossover where ``|L| - 1``
does; each polished by brentq on the exact response. ``GM = -20 log10 |L|``, ``PM = 180 +
arg L``; the readable figures of margins.json (docs/theory.md): the smallest positive GM
(increase), minus the negative one nearest 0 (reduction), ``|PM|`` of the smallest
``|PM|``. Closed-loop stability from the eigenvalues of the closed loop assembled in the
test (plant, law and filter states), ``|z| < 1``.
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from scipy import signal
from scipy.optimize import brentq

import flexlv
from flexlv.control.loop_analysis import analyze
from flexlv.control.requirements import LoopSet, Requirements
from flexlv.model.prepared import prepare_vehicle
from flexlv.model.vehicle import resolve_vehicle_path

DEG = math.pi / 180.0
#: Grid points on the unit circle, log-spaced 1e-5 rad/s .. just below pi / T: relative
#: spacing 9e-5, so 300 points across the half-power band 2 zeta w of the lightest mode
#: (zeta = 0.0145) and no two crossings in one interval.
N_GRID = 200_000
# (vehicle, filter, linearisation times [s]): lift-off region, max q / design point, late
# burn; titan2's 100 s lies between two nodes of its gain schedule (90 and 110 s)
CASES = [("falcon9", "elliptic", (30.0, 71.0, 120.0)),
         ("falcon9", "notch", (30.0, 71.0, 120.0)),
         ("titan2", "elliptic", (20.0, 60.0, 100.0))]
# Tolerances. margins.json (analyze): flexlv polishes every crossing on the exact
# response as the oracle does (to 1e-14 relative in frequency), so what separates the two
# is round-off: two ZOH computations (scipy's Pade expm against flexlv's scaled Taylor
# series, both ~1e-13 relative) and two response evaluations; observed 1e-9 dB / deg.
# 1e-6 leaves three orders for another platform's round-off (issue 30 asks 0.05 dB /
# 0.1 deg). LoopSet.loop_figures (the requirement table's fast path) interpolates L
# linearly between the points of its own log grid (1500 points, spacing d = 6.4e-3 in
# ln w; the bending bands, where it is denser, hold no rigid crossing): the error in ln L
# is at most d^2 / 8 max |d^2 ln L / d(ln w)^2|, and each first-order factor of L
# contributes at most 1/2 to that curvature, about a dozen of them (servo, plant, law,
# filter): 3e-5, i.e. 2.6e-4 dB and 1.7e-3 deg (observed 1.9e-4 dB, 2.7e-4 deg);
# tolerances about twice that.
MARGIN_TOL = 1e-6
FAST_TOL_DB, FAST_TOL_DEG = 5e-4, 3e-3


def _toml(name: str) -> dict:
    return tomllib.loads(resolve_vehicle_path(name).read_text())


def law_gains(doc: dict, t: float) -> tuple[float, float, float]:
    """``(k_att [rad/rad], k_int [1/s], k_rate [rad/(rad/s)])`` of ``[control.pitch_yaw]``
    at ``t`` [s]: linear in the schedule's time, held beyond its ends."""
    c = doc["control"]["pitch_yaw"]
    times = np.atleast_1d(np.asarray(c.get("schedule_time_s", [0.0]), float))

    def at(key: str) -> float:
        v = np.atleast_1d(np.asarray(c[key], float))
        return float(np.interp(t, times, v)) if v.size > 1 else float(v[0])

    return (at("attitude_gain_deg_per_rad") * DEG, at("integral_ratio_per_s"),
            at("rate_gain_deg_per_rad_s") * DEG)


def discrete_servo_plant(model, doc: dict) -> tuple[np.ndarray, ...]:
    """``(Phi, Gamma, C, D)`` of servo and plant under the zero-order hold: input the
    gimbal command [rad], outputs the model's."""
    wn = float(doc["actuator"]["natural_frequency_rad_s"])
    zeta = float(doc["actuator"]["damping_ratio"])
    T = 1.0 / float(doc["control"]["flight_computer_rate_hz"])
    As, Bs, Cs, Ds = signal.tf2ss([wn**2], [1.0, 2.0 * zeta * wn, wn**2])
    A, B, C, D = (np.asarray(m, float) for m in (model.A, model.B, model.C, model.D))
    assert model.E is None  # no tail-wags-dog term in these vehicles' models
    n, ns = A.shape[0], As.shape[0]
    Ac = np.block([[A, B @ Cs], [np.zeros((ns, n)), As]])
    Bc = np.vstack([B @ Ds, Bs])
    Cc = np.hstack([C, D @ Cs])
    Phi, Gam, Cd, Dd, _ = signal.cont2discrete((Ac, Bc, Cc, D @ Ds), T, method="zoh")
    return Phi, Gam, Cd, Dd


class FlightLoop:
    """The test's flight loop of one channel model, gains and filter sections."""

    def __init__(self, model, doc: dict, t: float, sos: np.ndarray) -> None:
        self.T = 1.0 / float(doc["control"]["flight_computer_rate_hz"])
        self.Phi, self.Gam, C, D = discrete_servo_plant(model, doc)
        rows = [model.outputs.index("pitch_meas_rad"), model.outputs.index("q_meas_radps")]
        self.Cy, self.Dy = C[rows], D[rows]
        assert np.all(self.Dy == 0.0)  # a held, strictly proper plant
        self.k_att, self.k_int, self.k_rate = law_gains(doc, t)
        self.sos = np.asarray(sos, float)
        self._margins: tuple | None = None

    def response(self, w: np.ndarray) -> np.ndarray:
        """``L(e^{j w T})`` at frequencies ``w`` [rad/s]."""
        w = np.atleast_1d(np.asarray(w, float))
        z = np.exp(1j * w * self.T)
        n = self.Phi.shape[0]
        out = np.empty(w.shape, complex)
        for k in range(0, w.size, 20_000):  # C (zI - Phi)^-1 Gamma, one solve per point
            zk = z[k:k + 20_000]
            x = np.linalg.solve(zk[:, None, None] * np.eye(n) - self.Phi,
                                np.broadcast_to(self.Gam, (zk.size, n, 1)))[..., 0]
            p = x @ self.Cy.T
            k_theta = self.k_att * (1.0 + self.k_int * 0.5 * self.T * (zk + 1.0) / (zk - 1.0))
            _, f = signal.sosfreqz(self.sos, worN=w[k:k + 20_000] * self.T)
            out[k:k + 20_000] = f * (k_theta * p[:, 0] + self.k_rate * p[:, 1])
        return out

    def margins(self) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
        """Gain margins ``[(dB, rad/s)]`` at the phase crossovers and phase margins
        ``[(deg, rad/s)]`` at the gain crossovers (computed once)."""
        if self._margins is None:
            self._margins = self._crossings()
        return self._margins

    def _crossings(self) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
        nyq = math.pi / self.T
        w = np.geomspace(1e-5, nyq * (1.0 - 1e-9), N_GRID)
        h = self.response(w)
        gms, pms = [], []
        im = h.imag
        for i in np.flatnonzero(np.signbit(im[:-1]) != np.signbit(im[1:])):
            if h.real[i] >= 0.0 or h.real[i + 1] >= 0.0:
                continue  # not across the negative real axis (or through the origin)
            x = brentq(lambda v: self.response(v)[0].imag, w[i], w[i + 1], xtol=1e-14 * w[i])
            gms.append((-20.0 * math.log10(abs(self.response(x)[0])), x))
        h_nyq = self.response(np.array([nyq]))[0]  # real at z = -1
        if h_nyq.real < 0.0 and abs(h_nyq) > 0.0:
            gms.append((-20.0 * math.log10(abs(h_nyq)), nyq))
        lm = np.log(np.abs(h))
        for i in np.flatnonzero(np.signbit(lm[:-1]) != np.signbit(lm[1:])):
            x = brentq(lambda v: math.log(abs(self.response(v)[0])), w[i], w[i + 1],
                       xtol=1e-14 * w[i])
            r = self.response(x)[0]
            pm = 180.0 + math.degrees(math.atan2(r.imag, r.real))
            pms.append((pm - 360.0 * math.ceil((pm - 180.0) / 360.0), x))
        return gms, pms

    def closed_loop_poles(self, gain: float = 1.0) -> np.ndarray:
        """Eigenvalues of the closed loop with the loop gain times ``gain``: plant, the
        law's states ``(I_(k-1), e_(k-1))`` and the filter sections in series."""
        T, ka, ki, kr = self.T, self.k_att, self.k_int, self.k_rate
        # raw_k = k_att (e_k + k_int I_k) - k_rate q_k, e = -theta_m, I_k = I + T/2 (e + e_prev)
        Ak = np.array([[1.0, 0.5 * T], [0.0, 0.0]])
        Bk = np.array([[-0.5 * T, 0.0], [-1.0, 0.0]])
        Ck = np.array([[ka * ki, ka * ki * 0.5 * T]])
        Dk = np.array([[-ka * (1.0 + 0.5 * ki * T), -kr]])
        Af, Bf, Cf, Df = signal.zpk2ss(*signal.sos2zpk(self.sos))
        Af, Bf, Cf, Df = (np.atleast_2d(m) for m in (Af, Bf, Cf, Df))
        nf = Af.shape[0]
        Cy = self.Cy
        # u = gain (Cf f + Df raw), raw = Ck s + Dk Cy x
        Ux = gain * Df @ Dk @ Cy
        Us = gain * Df @ Ck
        Uf = gain * Cf
        top = np.hstack([self.Phi + self.Gam @ Ux, self.Gam @ Us, self.Gam @ Uf])
        mid = np.hstack([Bk @ Cy, Ak, np.zeros((2, nf))])
        bot = np.hstack([Bf @ Dk @ Cy, Bf @ Ck, Af])
        return np.linalg.eigvals(np.vstack([top, mid, bot]))


def readable(gms, pms) -> dict:
    """margins.json's readable figures of the crossings."""
    up = [g for g, _ in gms if g > 0.0]
    down = [g for g, _ in gms if g < 0.0]
    pm = min(pms, key=lambda p: abs(p[0]))[0] if pms else None
    return {"gain_increase_margin_db": min(up) if up else None,
            "gain_reduction_margin_db": -max(down) if down else None,
            "phase_margin_abs_deg": None if pm is None else abs(pm)}


@pytest.fixture(scope="module", params=CASES, ids=lambda c: f"{c[0]}-{c[1]}")
def case(request):
    name, filt, times = request.param
    vehicle = prepare_vehicle(name)
    lin = flexlv.linearize_trajectory(vehicle, np.array(times))
    record = analyze(vehicle, filt, linearization=lin, actuator_loops=False,
                     axes=("pitch",)).margins_record()
    fcp = vehicle.flight_computer(filt)
    doc = _toml(name)
    # the flight computer's channels are (roll, pitch, yaw): pitch is 1
    loops = [FlightLoop(m, doc, float(t), fcp.filter_sos[1])
             for m, t in zip(lin.pitch, lin.times, strict=True)]
    return name, filt, vehicle, lin, record, fcp, doc, loops


def test_law_gains_and_rate_are_the_flight_computers(case) -> None:
    """The gains the test reads from the file are the flight computer's (linear in its
    schedule's time), and so is its period: to round-off (1e-12)."""
    _, _, _, lin, _, fcp, doc, loops = case
    assert fcp.dt == pytest.approx(loops[0].T, rel=1e-12)
    for t, loop in zip(lin.times, loops, strict=True):
        fc = [float(np.interp(t, fcp.gain_times, table[:, 1]))
              for table in (fcp.k_att, fcp.k_int, fcp.k_rate)]
        assert (loop.k_att, loop.k_int, loop.k_rate) == pytest.approx(tuple(fc), rel=1e-12)


def test_flight_loop_margins_equal_margins_json(case) -> None:
    """Independent check of `flexlv analyze`'s margins.json: at every linearisation time
    the readable gain increase / reduction and phase margin of the flight loop, and their
    closed-loop verdict, equal the test's loop (module docstring) to MARGIN_TOL; at the
    design point every phase crossover margins.json lists is one of the test's, at the
    same frequency (1e-8 relative), except where the test's Nyquist-frequency crossover
    (z = -1) sits, which flexlv's grid, ending below pi / T, does not report."""
    name, filt, _, lin, record, _, _, loops = case
    along = {p["t_s"]: p for p in record["along_trajectory"]}
    for t, loop in zip(lin.times, loops, strict=True):
        gms, pms = loop.margins()
        mine = readable(gms, pms)
        ref = along[float(t)]
        for key, value in mine.items():
            assert value is not None and ref[key] is not None, (name, filt, t, key)
            assert value == pytest.approx(ref[key], abs=MARGIN_TOL), (name, filt, t, key)
        poles = loop.closed_loop_poles()
        assert ref["closed_loop_stable"] == bool(np.max(np.abs(poles)) < 1.0)
        if float(t) == lin.design_time:
            nyq = math.pi / loop.T
            inner = sorted(g for g in gms if g[1] < nyq)
            listed = sorted((g["db"], g["rad_s"]) for g in record["gain_margins_db"])
            assert len(listed) == len(inner), (inner, listed)
            for (a_db, a_w), (b_db, b_w) in zip(inner, listed, strict=True):
                assert a_db == pytest.approx(b_db, abs=MARGIN_TOL)
                assert a_w == pytest.approx(b_w, rel=1e-8)
            assert mine["gain_increase_margin_db"] == pytest.approx(
                record["gain_increase_margin_db"], abs=MARGIN_TOL)
            assert mine["phase_margin_abs_deg"] == pytest.approx(
                record["phase_margin_abs_deg"], abs=MARGIN_TOL)


def test_flight_loop_margins_mean_what_they_say(case) -> None:
    """The oracle checks itself on its own closed loop: stable at nominal gain (every pole
    decays at 5e-4 1/s at least, five times flexlv's neutral tolerance ln(1.02) / 200 s,
    so the verdict is no matter of round-off; the slowest, a real drift pole of the late
    burn, decays at 9.6e-4 1/s),
    and the loop gain raised by the increase margin plus 0.05 dB, or lowered by the
    reduction margin plus 0.05 dB, puts a pole outside the unit circle, while 0.05 dB
    less keeps every pole inside (a gain margin is where a closed-loop pole crosses the
    circle, at ``k L = -1``). 0.05 dB moves a crossing pole by ~1e-3 in |z| here."""
    _, _, _, _, _, _, _, loops = case
    for loop in loops:
        gms, pms = loop.margins()
        r = readable(gms, pms)
        z = np.abs(loop.closed_loop_poles())
        assert np.max(np.log(z[z > 0.0])) / loop.T < -5e-4
        for db in (r["gain_increase_margin_db"], -r["gain_reduction_margin_db"]):
            outward = math.copysign(0.05, db)
            assert np.max(np.abs(loop.closed_loop_poles(10 ** ((db - outward) / 20)))) < 1.0
            assert np.max(np.abs(loop.closed_loop_poles(10 ** ((db + outward) / 20)))) > 1.0


def test_requirement_tables_fast_figures_equal_the_oracle(case) -> None:
    """The requirement table's fast path (``LoopSet.loop_figures``: the loop's response on
    its own grid, the plant under the hold by eigen-decomposition) gives the same rigid
    margins, within FAST_TOL_DB / FAST_TOL_DEG (its linear interpolation, module
    constants). It judges the rigid body only: crossings within 0.8-1.25 of a bending
    frequency are the mode's, so the oracle's figures are taken without those (none of
    the readable ones lies there in these cases: checked)."""
    _, filt, vehicle, lin, _, _, _, loops = case
    loop_set = LoopSet(vehicle, lin, Requirements(qbar_fraction=0.0, channels=("pitch",)))
    figures = {t: f for t, ch, corner, f in loop_set.loop_figures(vehicle.filter(filt))
               if corner == -1}
    assert sorted(figures) == sorted(float(t) for t in lin.times)
    for t, loop, model in zip(lin.times, loops, lin.pitch, strict=True):
        bend = np.array([math.sqrt(-model.A[i + 1, i]) for i, s in enumerate(model.states)
                         if s.startswith("xi") and "_" not in s])

        def rigid(w: float, bend=bend) -> bool:
            return not np.any((w >= 0.8 * bend) & (w <= 1.25 * bend))

        gms, pms = loop.margins()
        mine = readable([g for g in gms if rigid(g[1])], [p for p in pms if rigid(p[1])])
        assert readable(gms, pms) == mine  # the readable figures are rigid-body ones
        fig = figures[float(t)]
        assert fig.gain_increase_db == pytest.approx(mine["gain_increase_margin_db"],
                                                     abs=FAST_TOL_DB)
        assert fig.gain_reduction_db == pytest.approx(mine["gain_reduction_margin_db"],
                                                      abs=FAST_TOL_DB)
        assert fig.phase_margin_deg == pytest.approx(mine["phase_margin_abs_deg"],
                                                     abs=FAST_TOL_DEG)
