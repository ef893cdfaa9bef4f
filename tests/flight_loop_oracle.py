"""The flight loop assembled in the tests, from nothing of flexlv's (issue 30, items 1-2).

Nothing here imports flexlv: a channel's frozen-time plant (``A, B, C, D`` from gimbal angle
to measured attitude and rate, any object with those attributes and ``inputs``,
``outputs``), the vehicle file as a dict (read with tomllib by the caller) and the filter
sections the flight computer runs are the inputs; the rest is built here from the textbook:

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
``|PM|``. Closed-loop stability from the eigenvalues of the closed loop assembled here
(plant, law and filter states).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import signal
from scipy.optimize import brentq

DEG = math.pi / 180.0
#: Grid points on the unit circle, log-spaced 1e-5 rad/s .. just below pi / T: relative
#: spacing 9e-5, so 300 points across the half-power band 2 zeta w of the lightest mode
#: (zeta = 0.0145) and no two crossings in one interval.
N_GRID = 200_000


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


#: The measured attitude and rate outputs of a channel model, by its input (the paper's
#: decoupling: delta_E drives pitch, delta_R yaw; the same law runs on both).
MEASURED = {"delta_e_rad": ("pitch_meas_rad", "q_meas_radps"),
            "delta_r_rad": ("yaw_meas_rad", "r_meas_radps")}


class FlightLoop:
    """The test's flight loop of one channel model (pitch or yaw), gains and filter
    sections."""

    def __init__(self, model, doc: dict, t: float, sos: np.ndarray) -> None:
        self.T = 1.0 / float(doc["control"]["flight_computer_rate_hz"])
        self.Phi, self.Gam, C, D = discrete_servo_plant(model, doc)
        # the measured attitude and rate of the channel (pitch: theta, q; yaw: psi, r)
        attitude, rate = MEASURED[model.inputs[0]]
        rows = [model.outputs.index(attitude), model.outputs.index(rate)]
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
        return np.linalg.eigvals(self.closed_loop_matrix(gain))

    def closed_loop_matrix(self, gain: float = 1.0) -> np.ndarray:
        """The closed loop's state-transition matrix (one period) with the loop gain times
        ``gain``: states plant, law ``(I_(k-1), e_(k-1))``, filter sections."""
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
        return np.vstack([top, mid, bot])


def readable(gms, pms) -> dict:
    """margins.json's readable figures of the crossings."""
    up = [g for g, _ in gms if g > 0.0]
    down = [g for g, _ in gms if g < 0.0]
    pm = min(pms, key=lambda p: abs(p[0]))[0] if pms else None
    return {"gain_increase_margin_db": min(up) if up else None,
            "gain_reduction_margin_db": -max(down) if down else None,
            "phase_margin_abs_deg": None if pm is None else abs(pm)}
