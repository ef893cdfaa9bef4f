"""Attitude-loop design and analysis: the paper's PID-type controller with a bending filter,
the loop broken at the actuator, margins and responses along the trajectory.

Architecture (docs/decisions.md, "Controller architecture"): per channel

    delta = F(s) [ K_att (1 + k_int / s) (theta_ref - theta_m) - K_rate q_m ]

PI on the measured attitude error, P on the measured rate, the bending filter F in the
forward path; the flight computer (:func:`flexlv.core.flight_computer.flight_computer_step`)
runs exactly this law in discrete time. The paper's K_PI(s) = -214.2862 (1 + 0.1/s) and
K_P = -114.5916 are deg of gimbal per rad (of error and of rate): K_att = -3.74,
K_rate = -2.0 in rad/rad.

Two loop conventions (docs/decisions.md, "The loop judged as it flies"):

* **flight** (the default of :func:`analyze`): the loop as it flies. The plant with the
  vehicle's second-order TVC servo (rate and position limits ignored, as usual for a
  linear analysis) is discretised with a zero-order hold at the flight-computer period
  ``dt`` (plus the computation delay, 0 in flexlv: the command is applied at the sample
  at which the sensors are read); the controller is the flight computer's discrete law:
  Tustin PI integrator, rate gain and the bending filter as its Tustin second-order
  sections (:meth:`BendingFilter.discrete_sos`). A **discrete-time loop** was chosen over
  a Pade approximation of half a period: it is exact for the sampled frozen-time model
  (the hold and the sampling are not approximated) and it carries the digital filter's
  own frequency warping, which a continuous F(s) with a Pade hold does not see; the Pade
  loop (:func:`pade_loop_elements`) is kept as a check and agrees at Falcon 9's design
  point (tests/test_control_design.py).
* **paper**: the paper's convention: the gimbal follows the command, the loop and the
  filter are continuous, no hold.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import control
import numpy as np

from flexlv.analysis.filters import BendingFilter, filter_by_name
from flexlv.analysis.linearize import LinearModel, TrajectoryLinearization
from flexlv.analysis.margins import LoopMargins, frequency_grid, loop_margins, peak_gain_db
from flexlv.units import DEG

#: Loop conventions: the loop as it flies and the paper's.
CONVENTIONS = ("flight", "paper")


@dataclass(frozen=True)
class ChannelController:
    """Gains of one channel in rad/rad and its bending filter.

    Attributes
    ----------
    k_att : float
        Attitude gain K_att [rad of command per rad of error].
    k_int : float
        Integral ratio [1/s]: K_PI(s) = K_att (1 + k_int / s).
    k_rate : float
        Rate gain K_rate [rad of command per rad/s].
    bending_filter : BendingFilter
        F(s), continuous (the flight computer runs its Tustin form).
    """

    k_att: float
    k_int: float
    k_rate: float
    bending_filter: BendingFilter

    def pi(self) -> control.TransferFunction:
        """K_PI(s) = K_att (s + k_int) / s [rad/rad]."""
        return control.tf([self.k_att, self.k_att * self.k_int], [1.0, 0.0])


def paper_pitch_controller(bending_filter: BendingFilter | str = "elliptic"
                           ) -> ChannelController:
    """The paper's pitch/yaw controller (section Control Design): K_P = -114.5916 and
    K_PI(s) = -214.2862 (1 + 0.1/s) in deg per rad, with the given bending filter.

    Parameters
    ----------
    bending_filter : BendingFilter or str, optional
        Bending filter, or the name of one of the vehicle's filters (default ``"elliptic"``).
    """
    bf = filter_by_name(bending_filter) if isinstance(bending_filter, str) else bending_filter
    return ChannelController(k_att=-214.2862 * DEG, k_int=0.1, k_rate=-114.5916 * DEG,
                             bending_filter=bf)


def vehicle_pitch_controller(vf, bending_filter: BendingFilter | str = "elliptic",
                             t_s: float = 0.0) -> ChannelController:
    """The pitch/yaw controller of a vehicle file (``[control.pitch_yaw]``, deg per rad) at
    flight time ``t_s`` [s] (scheduled gains interpolated as the flight computer does).

    Parameters
    ----------
    vf : VehicleFile
        Validated vehicle file.
    bending_filter : BendingFilter or str, optional
        Bending filter, or the name of one of the vehicle's filters (default ``"elliptic"``).
    t_s : float, optional
        Flight time at which scheduled gains are interpolated [s] (default 0).
    """
    bf = filter_by_name(bending_filter) if isinstance(bending_filter, str) else bending_filter
    c = vf.control.pitch_yaw
    ts = c.times()

    def at(name: str) -> float:
        return float(np.interp(t_s, ts, c.table(name)))

    return ChannelController(k_att=at("attitude_gain_deg_per_rad") * DEG,
                             k_int=at("integral_ratio_per_s"),
                             k_rate=at("rate_gain_deg_per_rad_s") * DEG, bending_filter=bf)


@dataclass(frozen=True)
class LoopElements:
    """What sits between the controller output and the plant input.

    Attributes
    ----------
    actuator_wn_rad_s, actuator_zeta : float or None
        Second-order TVC servo [rad/s], [-] (None: the gimbal follows the command, as in
        the paper's transfer functions).
    delay_s : float
        Pure delay (first-order Pade) of a continuous loop [s], e.g. the zero-order hold's
        half period plus the computation delay; 0 for none. Not used by a discrete loop.
    sample_time_s : float or None
        Flight-computer period [s]: the loop is discrete (plant and actuator under a
        zero-order hold, the controller and the filter's Tustin sections at this rate).
        None: a continuous loop.
    computation_delay_s : float
        Time from the sensor sample to the command being applied [s], in
        ``[0, sample_time_s)`` (discrete loop only; flexlv's flight computer: 0).
    """

    actuator_wn_rad_s: float | None = None
    actuator_zeta: float = 0.7
    delay_s: float = 0.0
    sample_time_s: float | None = None
    computation_delay_s: float = 0.0

    def __post_init__(self) -> None:
        dt = self.sample_time_s
        if dt is not None and not (np.isfinite(dt) and dt > 0.0):
            raise ValueError(f"sample_time_s must be positive, got {dt!r}")
        tau = float(self.computation_delay_s)
        if tau < 0.0 or (dt is None and tau > 0.0) or (dt is not None and tau >= dt):
            raise ValueError("computation_delay_s must lie in [0, sample_time_s) and needs "
                             f"a discrete loop, got {tau!r}")
        if dt is not None and self.delay_s:
            raise ValueError("delay_s (Pade) is for a continuous loop; a discrete loop "
                             "holds exactly")

    @property
    def discrete(self) -> bool:
        """True for the sampled (flight) loop."""
        return self.sample_time_s is not None

    @property
    def convention(self) -> str:
        """``"flight"`` (discrete loop with servo and hold), ``"paper"`` (continuous, no
        servo, no delay) or ``"continuous"`` (servo and/or Pade delay, continuous)."""
        if self.discrete:
            return "flight"
        return "paper" if not self.actuator_wn_rad_s and not self.delay_s else "continuous"

    def to_dict(self) -> dict:
        """JSON-able record (``margins.json`` ``loop_elements``)."""
        return {"actuator_wn_rad_s": self.actuator_wn_rad_s,
                "actuator_zeta": self.actuator_zeta, "delay_s": self.delay_s,
                "sample_time_s": self.sample_time_s,
                "computation_delay_s": self.computation_delay_s,
                "hold": "zoh (discrete loop)" if self.discrete else (
                    "pade" if self.delay_s else "none")}

    def system(self) -> control.StateSpace:
        """Unit-gain SISO system of the actuator and the delay."""
        sys = control.ss([], [], [], [[1.0]])
        if self.actuator_wn_rad_s:
            wn = self.actuator_wn_rad_s
            sys = control.ss(control.tf([wn**2], [1.0, 2 * self.actuator_zeta * wn, wn**2]))
        if self.delay_s > 0.0:
            num, den = control.pade(self.delay_s, 1)
            sys = control.series(control.ss(control.tf(num, den)), sys)
        return sys


def pade_loop_elements(vf, computation_delay_s: float = 0.0) -> LoopElements:
    """The vehicle's actuator and its flight computer's hold as a continuous delay of half
    a period plus ``computation_delay_s`` [s] (first-order Pade): the check of the
    discrete flight loop.

    Parameters
    ----------
    vf : VehicleFile
        Validated vehicle file.
    computation_delay_s : float, optional
        Flight-computer computation delay [s] (default 0).
    """
    a = vf.actuator
    return LoopElements(actuator_wn_rad_s=a.natural_frequency_rad_s, actuator_zeta=a.damping_ratio,
                        delay_s=0.5 / vf.control.flight_computer_rate_hz + computation_delay_s)


#: The former name of :func:`pade_loop_elements` (``--with-actuator``'s loop).
vehicle_loop_elements = pade_loop_elements


def flight_loop_elements(vf, computation_delay_s: float = 0.0) -> LoopElements:
    """The loop as it flies: the vehicle's TVC servo and the flight computer's sampling,
    zero-order hold and computation delay [s] (flexlv's flight computer: 0).

    Parameters
    ----------
    vf : VehicleFile
        Validated vehicle file.
    computation_delay_s : float, optional
        Flight-computer computation delay [s] (default 0).
    """
    a = vf.actuator
    return LoopElements(actuator_wn_rad_s=a.natural_frequency_rad_s, actuator_zeta=a.damping_ratio,
                        sample_time_s=1.0 / vf.control.flight_computer_rate_hz,
                        computation_delay_s=computation_delay_s)


def _actuated(model: LinearModel, elements: LoopElements) -> tuple[np.ndarray, ...]:
    """``(A, B, C)`` of the channel model with the continuous servo in front (input:
    gimbal command [rad]; outputs: the model's)."""
    A, B, C = (np.asarray(m, float) for m in (model.A, model.B, model.C))
    wn = elements.actuator_wn_rad_s
    if not wn:
        return A, B, C
    n = A.shape[0]
    Aa = np.zeros((n + 2, n + 2))
    Aa[:n, :n] = A
    Aa[:n, n] = B[:, 0]
    Aa[n, n + 1] = 1.0
    Aa[n + 1, n] = -wn**2
    Aa[n + 1, n + 1] = -2.0 * elements.actuator_zeta * wn
    Ba = np.zeros((n + 2, 1))
    Ba[n + 1, 0] = wn**2
    E = getattr(model, "E", None)
    if E is not None:
        # tail-wags-dog: the plant feels the servo's acceleration
        # delta'' = wn^2 (u - delta) - 2 zeta wn delta'
        e = np.asarray(E, float)[:, 0]
        Aa[:n, n] += -wn**2 * e
        Aa[:n, n + 1] += -2.0 * elements.actuator_zeta * wn * e
        Ba[:n, 0] += wn**2 * e
    Ca = np.hstack([C, np.zeros((C.shape[0], 2))])
    return Aa, Ba, Ca


def expm_batched(M: np.ndarray, order: int = 16) -> np.ndarray:
    """Matrix exponentials of a stack ``(..., n, n)`` by scaling and squaring of a Taylor
    series (batched matrix products; ``scipy.linalg.expm`` loops over the stack).

    The stack is scaled by ``2^-s`` so that every scaled matrix has an infinity norm
    below 1/4; the truncation error of the order-16 series is then below ``1e-25``
    relative, far under the round-off of the ``s`` squarings.

    Parameters
    ----------
    M : numpy.ndarray
        Stack of square matrices, shape ``(..., n, n)``.
    order : int, optional
        Order of the Taylor series (default 16).
    """
    M = np.asarray(M, float)
    n = M.shape[-1]
    if M.size == 0:
        return np.broadcast_to(np.eye(n), M.shape).copy()
    norm = float(np.max(np.abs(M).sum(axis=-1)))
    sq = max(0, int(np.ceil(np.log2(norm / 0.25)))) if norm > 0.25 else 0
    X = M / 2.0**sq
    eye = np.eye(n)
    E = eye + X / order
    for k in range(order - 1, 0, -1):
        E = eye + (X @ E) / k
    for _ in range(sq):
        E = E @ E
    return E


def zoh_discretize(A: np.ndarray, B: np.ndarray, dt_s: float, delay_s: float = 0.0
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation with a computation delay, batched.

    The command computed from the sample at ``t_k`` is applied at ``t_k + delay`` and
    held until ``t_{k+1} + delay``:
    ``x_{k+1} = Phi x_k + G0 u_k + G1 u_{k-1}``.

    Parameters
    ----------
    A : ndarray (..., n, n)
        Continuous state matrices [1/s].
    B : ndarray (..., n, 1)
        Continuous input matrices.
    dt_s : float
        Sample period [s].
    delay_s : float
        Computation delay [s], in ``[0, dt_s)``.

    Returns
    -------
    Phi, G0, G1 : ndarray
        ``(..., n, n)``, ``(..., n, 1)``, ``(..., n, 1)``; ``G1`` is zero without delay.
    """
    expm = expm_batched
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    n, m = A.shape[-1], B.shape[-1]
    M = np.zeros((*A.shape[:-2], n + m, n + m))
    M[..., :n, :n] = A
    M[..., :n, n:] = B

    def block(h: float) -> tuple[np.ndarray, np.ndarray]:
        E = expm(M * h)
        return E[..., :n, :n], E[..., :n, n:]

    if delay_s <= 0.0:
        Phi, G0 = block(dt_s)
        return Phi, G0, np.zeros_like(G0)
    Phi_a, Ga = block(dt_s - delay_s)  # u_k acts over [t_k + delay, t_{k+1}]
    Phi_b, Gb = block(delay_s)  # u_{k-1} over [t_k, t_k + delay]
    return Phi_a @ Phi_b, Ga, Phi_a @ Gb


def _discrete_plant(model: LinearModel, elements: LoopElements) -> control.StateSpace:
    """Command -> every output of the channel model, servo and hold included, sampled at
    the flight-computer rate (the previous command is a state when there is a
    computation delay)."""
    dt = float(elements.sample_time_s)
    A, B, C = _actuated(model, elements)
    tau = float(elements.computation_delay_s)
    Phi, G0, G1 = zoh_discretize(A, B, dt, tau)
    if tau > 0.0:
        n = A.shape[0]
        Phi = np.block([[Phi, G1], [np.zeros((1, n)), np.zeros((1, 1))]])
        G0 = np.vstack([G0, [[1.0]]])
        C = np.hstack([C, np.zeros((C.shape[0], 1))])
    return control.ss(Phi, G0, C, np.zeros((C.shape[0], 1)), dt)


def digital_filter(bending_filter: BendingFilter, dt_s: float) -> control.StateSpace:
    """The flight computer's bending filter: its Tustin second-order sections
    (:meth:`BendingFilter.discrete_sos`) at period ``dt_s`` [s], as one discrete state
    space (sections in series).

    Parameters
    ----------
    bending_filter : BendingFilter
        The continuous bending filter.
    dt_s : float
        Flight-computer sample period [s].
    """
    sys = control.ss([], [], [], [[1.0]], dt_s)
    for sec in np.asarray(bending_filter.discrete_sos(dt_s), float):
        b, a = sec[:3] / sec[3], sec[3:] / sec[3]
        if b[2] == 0.0 and a[2] == 0.0:  # a first-order section
            b, a = b[:2], a[:2]
        if len(a) > 1 and np.all(a[1:] == 0.0) and np.all(b[1:] == 0.0):
            sys = sys * b[0]
            continue
        sys = control.series(sys, control.ss(control.tf(b, a, dt_s)))
    return sys


def _digital_feedback_gains(ctrl: ChannelController, dt_s: float) -> control.StateSpace:
    """``K_PI(z) theta_m + K_rate q_m`` of the flight computer (Tustin integral
    ``I_k = I_{k-1} + dt/2 (e_k + e_{k-1})``) as a 2-input discrete state space: state
    ``v_{k+1} = v_k + dt theta_k``, ``I_k = v_k + dt/2 theta_k``."""
    k_att, k_int, dt = ctrl.k_att, ctrl.k_int, dt_s
    return control.ss([[1.0]], [[dt, 0.0]], [[k_att * k_int]],
                      [[k_att * (1.0 + 0.5 * k_int * dt), ctrl.k_rate]], dt)


def _feedback_gains(ctrl: ChannelController) -> control.StateSpace:
    """``K_PI(s) theta_m + K_rate q_m`` as a 2-input state space (integrator state)."""
    return control.ss([[0.0]], [[1.0, 0.0]], [[ctrl.k_att * ctrl.k_int]],
                      [[ctrl.k_att, ctrl.k_rate]])


def _measured(model: LinearModel) -> control.StateSpace:
    """Command -> (measured attitude, measured rate) of a channel model."""
    rows = [0, 2]
    return control.ss(model.A, model.B, model.C[rows], model.D[rows])


def open_loop(model: LinearModel, ctrl: ChannelController,
              elements: LoopElements = LoopElements()) -> control.StateSpace:
    """Loop transfer broken at the actuator input, negative-feedback convention.

    ``L(s) = [K_PI(s) P_theta(s) + K_rate P_q(s)] E(s) F(s)`` with ``E`` the actuator and
    hold, ``F`` the bending filter, ``P_theta`` and ``P_q`` the measured attitude and rate
    per rad of command; the closed loop is stable when ``1 + L`` has no zeros in the right
    half plane. With ``elements.sample_time_s`` the loop is discrete (``dt`` set):
    ``L(z) = [K_PI(z) P_theta(z) + K_rate P_q(z)] F(z)`` with the flight computer's Tustin
    integral and filter sections and ``P`` the servo and plant under the hold; closed-loop
    stability is then ``|z| < 1``.

    Parameters
    ----------
    model : LinearModel
        Linear model of the plant.
    ctrl : ChannelController
        Channel controller (gains and bending filter).
    elements : LoopElements, optional
        Actuator, delay and sampling elements of the loop (default: none).
    """
    if elements.discrete:
        dt = float(elements.sample_time_s)
        P = _discrete_plant(model, elements)
        P = control.ss(P.A, P.B, P.C[[0, 2]], P.D[[0, 2]], dt)
        return control.series(digital_filter(ctrl.bending_filter, dt), P,
                              _digital_feedback_gains(ctrl, dt))
    F = control.ss(ctrl.bending_filter.to_control())
    return control.series(F, elements.system(), _measured(model), _feedback_gains(ctrl))


def closed_loop(model: LinearModel, ctrl: ChannelController,
                elements: LoopElements = LoopElements()) -> control.StateSpace:
    """Closed attitude loop: theta_ref [rad] -> true attitude [rad] (the paper's step
    response comparison); one copy of each block, so its poles are the closed-loop poles.

    The controller ``u = E F [K_att ((r - theta_m) + k_int z) - K_rate q_m]``,
    ``z' = r - theta_m``, closed around the plant by :func:`control.interconnect`. A
    discrete ``elements`` gives the sampled loop (the flight computer's law and filter,
    servo and plant under the hold; outputs at the samples).

    Parameters
    ----------
    model : LinearModel
        Linear model of the plant.
    ctrl : ChannelController
        Channel controller (gains and bending filter).
    elements : LoopElements, optional
        Actuator, delay and sampling elements of the loop (default: none).
    """
    if elements.discrete:
        dt = float(elements.sample_time_s)
        k = ctrl.k_att * (1.0 + 0.5 * ctrl.k_int * dt)
        law = control.ss([[1.0]], [[dt, -dt, 0.0]], [[ctrl.k_att * ctrl.k_int]],
                         [[k, -k, -ctrl.k_rate]], dt)
        c = control.series(law, digital_filter(ctrl.bending_filter, dt))
        P = _discrete_plant(model, elements)
    else:
        law = control.ss([[0.0]], [[1.0, -1.0, 0.0]], [[ctrl.k_att * ctrl.k_int]],
                         [[ctrl.k_att, -ctrl.k_att, -ctrl.k_rate]])
        F = control.ss(ctrl.bending_filter.to_control())
        c = control.series(law, F, elements.system())
        P = control.ss(model.A, model.B, model.C, model.D)
    controller = control.ss(c.A, c.B, c.C, c.D, c.dt, inputs=["r", "th_m", "q_m"],
                            outputs=["u"], name="controller")
    plant = control.ss(P.A, P.B, P.C, P.D, P.dt, inputs=["u"],
                       outputs=["th_m", "th_true", "q_m"], name="plant")
    return control.interconnect([controller, plant], inputs=["r"], outputs=["th_true"])


@dataclass(frozen=True)
class TrajectoryPoint:
    """Loop figures at one linearisation time."""

    t_s: float
    closed_loop_stable: bool
    worst_gain_margin_db: float
    phase_margin_deg: float

    def to_dict(self) -> dict:
        """JSON-able record."""
        return {"t_s": self.t_s, "closed_loop_stable": self.closed_loop_stable,
                "worst_gain_margin_db": _finite(self.worst_gain_margin_db),
                "phase_margin_deg": _finite(self.phase_margin_deg)}


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


@dataclass(frozen=True)
class LoopAnalysis:
    """Pitch-loop analysis of one controller along a trajectory (immutable).

    Attributes
    ----------
    controller : ChannelController
    elements : LoopElements
        What is in the loop besides the controller; ``elements.convention`` names the loop
        (``"flight"``: discrete, servo and hold; ``"paper"``: continuous, none).
    design_point_t_s : float
        Time of the design point [s].
    rigid, flexible : LoopMargins
        Margins of the rigid and flexible loops at the design point.
    bending_frequencies_rad_s : tuple of float
        Pitch-plane bending frequencies at the design point.
    bending_peaks_db : tuple of float
        Peak of |L| [dB] of the flexible loop near each bending frequency (gain-stabilised
        below 0 dB).
    along_trajectory : tuple of TrajectoryPoint
        Stability and margins of the flexible loop at every linearisation time.
    loop_rigid, loop_flexible : control.StateSpace
        The design-point loops (for plots).
    step_t_s, step_rigid, step_flexible : ndarray
        Unit attitude-step responses of the closed loops [s], [rad/rad] (at the samples of
        a discrete loop).
    paper : LoopAnalysis or None
        The same controller analysed in the paper's convention (no servo, continuous):
        :func:`analyze` always fills it beside its flight loop; None from
        :func:`analyze_loops`.
    """

    controller: ChannelController
    elements: LoopElements
    design_point_t_s: float
    rigid: LoopMargins
    flexible: LoopMargins
    bending_frequencies_rad_s: tuple[float, ...]
    bending_peaks_db: tuple[float, ...]
    along_trajectory: tuple[TrajectoryPoint, ...] = field(repr=False)
    loop_rigid: control.StateSpace = field(repr=False)
    loop_flexible: control.StateSpace = field(repr=False)
    step_t_s: np.ndarray = field(repr=False)
    step_rigid: np.ndarray = field(repr=False)
    step_flexible: np.ndarray = field(repr=False)
    paper: LoopAnalysis | None = field(default=None, repr=False)

    @property
    def convention(self) -> str:
        """Name of the analysed loop (``elements.convention``)."""
        return self.elements.convention

    def margins_record(self) -> dict:
        """``margins.json`` content.

        The top-level keys describe this loop (from :func:`analyze`: the flight loop, with
        servo and hold); ``paper_convention`` holds the same keys for the paper's
        convention (no servo, continuous), or None when it was not analysed.

        ``gain_margins_db`` lists every phase crossover of the flexible loop, ``db`` the
        gain change that makes it critical (negative: a gain reduction, the low-frequency
        aerodynamic margin). ``phase_crossover_rad_s`` is the frequency at which
        ``phase_margin_deg`` is read (the gain crossover, |L| = 1, of the smallest margin).
        ``upper_gain_margin_db`` is the smallest positive gain margin (the allowed gain
        increase). All frequencies in rad/s, also for a discrete loop.
        """
        rec = self._loop_record()
        rec["paper_convention"] = None if self.paper is None else self.paper._loop_record()
        return rec

    def _loop_record(self) -> dict:
        fl = self.flexible
        return {
            "convention": self.convention,
            "filter": {"name": self.controller.bending_filter.name,
                       "num": list(self.controller.bending_filter.num),
                       "den": list(self.controller.bending_filter.den)},
            "controller": {"k_att_rad_per_rad": self.controller.k_att,
                           "k_int_per_s": self.controller.k_int,
                           "k_rate_rad_per_rad_s": self.controller.k_rate},
            "loop_elements": self.elements.to_dict(),
            "design_point_t_s": self.design_point_t_s,
            "rigid_closed_loop_stable": bool(self.rigid.closed_loop_stable),
            "flexible_closed_loop_stable": bool(fl.closed_loop_stable),
            "gain_margins_db": [{"db": _finite(g.db), "rad_s": float(g.rad_s)}
                                for g in fl.gain_margins],
            "upper_gain_margin_db": _finite(fl.upper_gain_margin_db),
            "phase_margin_deg": _finite(fl.phase_margin_deg),
            "phase_crossover_rad_s": _finite(_pm_frequency(fl)),
            "rigid_gain_margins_db": [{"db": _finite(g.db), "rad_s": float(g.rad_s)}
                                      for g in self.rigid.gain_margins],
            "rigid_phase_margin_deg": _finite(self.rigid.phase_margin_deg),
            "bending_frequencies_rad_s": list(self.bending_frequencies_rad_s),
            "bending_peaks_db": [float(v) for v in self.bending_peaks_db],
            "along_trajectory": [p.to_dict() for p in self.along_trajectory],
        }

    def to_pandas(self):
        """Along-trajectory table: one row per linearisation time."""
        import pandas as pd

        return pd.DataFrame([p.to_dict() for p in self.along_trajectory])


def _pm_frequency(m: LoopMargins) -> float:
    if not m.phase_margins:
        return float("nan")
    best = min(m.phase_margins, key=lambda pm: abs(pm.deg))
    return float(best.rad_s)


def _worst_gain_margin(m: LoopMargins) -> float:
    return float(m.worst_gain_margin_db) if m.gain_margins else float("inf")


def analyze_loops(lin: TrajectoryLinearization, ctrl: ChannelController,
                  elements: LoopElements = LoopElements(), *, step_t_final_s: float = 10.0,
                  schedule: Callable[[float], ChannelController] | None = None
                  ) -> LoopAnalysis:
    """Margins and responses of the pitch loop with ``ctrl`` on every model of ``lin``.

    Parameters
    ----------
    lin : TrajectoryLinearization
        Channel models along the trajectory (:func:`linearize_trajectory`).
    ctrl : ChannelController
        Gains and bending filter at the design point.
    schedule : callable, optional
        ``t -> ChannelController`` for scheduled gains: the controller at each time of the
        trajectory (default: ``ctrl`` everywhere).
    elements : LoopElements
        Actuator and hold in the loop (default none, as in the paper's analysis;
        :func:`flight_loop_elements` for the loop as it flies).
    step_t_final_s : float
        Length of the step responses [s].

    Returns
    -------
    LoopAnalysis
        ``paper`` is None (see :func:`analyze` for both conventions).
    """
    from flexlv.analysis.linearize import pitch_channel

    d = lin.design_index
    flex_model = lin.pitch[d]
    rigid_model = pitch_channel(flex_model, ())
    L_f = open_loop(flex_model, ctrl, elements)
    L_r = open_loop(rigid_model, ctrl, elements)
    m_f = loop_margins(L_f)
    m_r = loop_margins(L_r)
    # natural frequency of each pitch-plane mode: xi_rate' = -w^2 xi + ...
    omegas = [float(np.sqrt(-flex_model.A[i + 1, i])) for i, name in
              enumerate(flex_model.states) if name.startswith("xi") and "_" not in name]
    peaks = tuple(peak_gain_db(L_f, w) for w in omegas)
    along = []
    for k, t in enumerate(lin.times):
        c_k = ctrl if schedule is None else schedule(float(t))
        L_k = open_loop(lin.pitch[k], c_k, elements)
        # a lighter base grid along the flight: the bands around the lightly damped roots
        # keep their refinement, the crossings are still refined by brentq
        m = loop_margins(L_k, frequency_grid(L_k, n=3000))
        along.append(TrajectoryPoint(t_s=float(t), closed_loop_stable=bool(m.closed_loop_stable),
                                     worst_gain_margin_db=_worst_gain_margin(m),
                                     phase_margin_deg=float(m.phase_margin_deg)))
    if elements.discrete:
        dt = float(elements.sample_time_s)
        t = np.arange(0.0, step_t_final_s + 0.5 * dt, dt)
    else:
        t = np.linspace(0.0, step_t_final_s, 2001)
    y_f = control.step_response(closed_loop(flex_model, ctrl, elements), t).outputs
    y_r = control.step_response(closed_loop(rigid_model, ctrl, elements), t).outputs
    return LoopAnalysis(
        controller=ctrl, elements=elements, design_point_t_s=lin.design_time, rigid=m_r,
        flexible=m_f, bending_frequencies_rad_s=tuple(omegas), bending_peaks_db=peaks,
        along_trajectory=tuple(along), loop_rigid=L_r, loop_flexible=L_f, step_t_s=t,
        step_rigid=np.asarray(y_r).ravel(), step_flexible=np.asarray(y_f).ravel())


def analyze(vehicle, bending_filter: BendingFilter | str = "elliptic", *,
            with_actuator: bool = False, linearization: TrajectoryLinearization | None = None
            ) -> LoopAnalysis:
    """Pitch-loop analysis of a vehicle's controller with a bending filter (one entry point):
    the loop as it flies, with the paper's convention beside it.

    Parameters
    ----------
    vehicle : Vehicle, VehicleFile, str or Path
        The prepared vehicle (or a name or path, prepared once): its ``[control.pitch_yaw]``
        gains (the bundled Falcon 9 carries the paper's).
    bending_filter : BendingFilter or str
        The filter, or the name of one of the vehicle's filters.
    with_actuator : bool
        Deprecated and ignored: both loops are always analysed (the flight loop at the top
        level, the paper's convention in ``paper``).
    linearization : TrajectoryLinearization, optional
        Reuse models already built by :func:`linearize_trajectory` for this vehicle.

    Returns
    -------
    LoopAnalysis
        The flight loop (:func:`flight_loop_elements`: the vehicle's second-order TVC
        servo, rate limit ignored, and the flight computer's zero-order hold, sampling and
        computation delay, as a discrete-time loop with the digital filter and law); its
        ``along_trajectory`` judges the flight loop at every time. ``paper`` holds the
        same analysis in the paper's convention (gimbal following the command,
        continuous), which reproduces the paper's margins.
    """
    from flexlv.analysis.linearize import linearize_trajectory
    from flexlv.model.prepared import as_vehicle

    v = as_vehicle(vehicle)
    vf = v.file
    lin = linearization if linearization is not None else linearize_trajectory(v)
    del with_actuator  # deprecated: both conventions are analysed
    bf = v.filter(bending_filter)
    ctrl = vehicle_pitch_controller(vf, bf, lin.design_time)
    scheduled = vf.control.pitch_yaw.schedule_time_s is not None

    def schedule(t: float) -> ChannelController:
        return vehicle_pitch_controller(vf, bf, t)

    sched = schedule if scheduled else None
    paper = analyze_loops(lin, ctrl, LoopElements(), schedule=sched)
    flight = analyze_loops(lin, ctrl, flight_loop_elements(vf), schedule=sched)
    return replace(flight, paper=paper)
