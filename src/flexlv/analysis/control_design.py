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
from flexlv.analysis.margins import (
    DiskMargin,
    LoopMargins,
    frequency_grid,
    loop_and_disk_margins,
    loop_margins,
    peak_gain_db,
    readable_margins,
)
from flexlv.units import DEG

#: Loop conventions: the loop as it flies and the paper's.
CONVENTIONS = ("flight", "paper")
#: The three attitude channels, in the order ``analyze`` reports them.
AXES = ("pitch", "yaw", "roll")
#: The margin conventions, written once (``margins.json`` ``conventions``, the CLI, the
#: report's glossary; docs/theory.md "Margin conventions").
MARGIN_CONVENTIONS = {
    "loop": "broken at the actuator command of the channel (negative feedback, 1 + L = 0 "
            "critical); per actuator: broken at one engine's gimbal command, every other "
            "loop closed",
    "gain_increase_margin_db": "how far the loop gain may be raised before instability "
                               "[dB, positive], at its phase crossover",
    "gain_reduction_margin_db": "how far the loop gain may be lowered before instability "
                                "[dB, positive] (the low-frequency aerodynamic margin of "
                                "an unstable vehicle), at its phase crossover",
    "phase_margin": "the smallest phase change that makes the loop critical [deg, "
                    "positive] at the gain crossover it belongs to; lag: the phase may be "
                    "delayed by it (usual), lead: advanced by it (a crossover beyond -180 "
                    "deg of a conditionally stable loop)",
    "disk_margin": "alpha = 1/max|S + (skew - 1)/2| (skew 0, balanced): every simultaneous "
                   "gain and phase variation in the disk is tolerated; given as its gain "
                   "range (increase / reduction, dB) and phase (deg)",
    "signed_fields": "gain_margins_db[].db, worst_gain_margin_db and phase_margin_deg keep "
                     "the older signed form: a negative gain margin is a reduction, a "
                     "negative phase margin a lead",
}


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


def vehicle_channel_controller(vf, axis: str, bending_filter: BendingFilter | str = "elliptic",
                               t_s: float = 0.0) -> ChannelController:
    """The controller of one channel of a vehicle file at flight time ``t_s`` [s]: pitch
    and yaw fly ``[control.pitch_yaw]`` with the bending filter, roll flies
    ``[control.roll]`` without one (the flight computer's layout,
    :func:`flexlv.analysis.filters.flight_computer_sos`).

    Parameters
    ----------
    vf : VehicleFile
        Validated vehicle file.
    axis : {"pitch", "yaw", "roll"}
        The channel.
    bending_filter : BendingFilter or str, optional
        Filter of the pitch and yaw channels (default ``"elliptic"``); ignored for roll.
    t_s : float, optional
        Flight time at which scheduled gains are interpolated [s] (default 0).
    """
    from flexlv.analysis.filters import no_filter

    if axis in ("pitch", "yaw"):
        return vehicle_pitch_controller(vf, bending_filter, t_s)
    if axis != "roll":
        raise ValueError(f"axis must be one of {AXES}, got {axis!r}")
    c = vf.control.roll
    ts = c.times()

    def at(name: str) -> float:
        return float(np.interp(t_s, ts, c.table(name)))

    return ChannelController(k_att=at("attitude_gain_deg_per_rad") * DEG,
                             k_int=at("integral_ratio_per_s"),
                             k_rate=at("rate_gain_deg_per_rad_s") * DEG,
                             bending_filter=no_filter())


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
    #: Readable margins (:func:`flexlv.analysis.margins.readable_margins`).
    readable: dict = field(default_factory=dict, repr=False)
    #: Balanced disk margin alpha [-] (0 when the closed loop is unstable).
    disk_alpha: float = float("nan")

    def to_dict(self) -> dict:
        """JSON-able record."""
        return {"t_s": self.t_s, "closed_loop_stable": self.closed_loop_stable,
                "worst_gain_margin_db": _finite(self.worst_gain_margin_db),
                "phase_margin_deg": _finite(self.phase_margin_deg),
                "gain_increase_margin_db": self.readable.get("gain_increase_margin_db"),
                "gain_reduction_margin_db": self.readable.get("gain_reduction_margin_db"),
                "phase_margin_abs_deg": self.readable.get("phase_margin_abs_deg"),
                "phase_margin_direction": self.readable.get("phase_margin_direction"),
                "disk_margin_alpha": _finite(self.disk_alpha)}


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
    #: The channel analysed ("pitch", "yaw" or "roll").
    axis: str = "pitch"
    #: Balanced disk margin of the flexible loop at the design point.
    disk: DiskMargin | None = field(default=None, repr=False)
    #: The other channels from :func:`analyze` (each with its own ``paper``), on the
    #: pitch analysis only; empty otherwise.
    axes: dict = field(default_factory=dict, repr=False)
    #: Margins with the loop broken at each engine's gimbal command, the others closed
    #: (:func:`actuator_loop_margins`), on the pitch analysis from :func:`analyze`.
    actuator_loops: tuple = field(default=(), repr=False)

    def axis_analysis(self, axis: str) -> LoopAnalysis:
        """The analysis of one channel (``"pitch"`` is this one).

        Parameters
        ----------
        axis : {"pitch", "yaw", "roll"}
            The channel.
        """
        if axis == self.axis:
            return self
        if axis not in self.axes:
            raise KeyError(f"no {axis} analysis (analyze() fills yaw and roll)")
        return self.axes[axis]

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

        From :func:`analyze`, ``pitch``, ``yaw`` and ``roll`` hold one block per channel,
        each with the top-level keys of a single channel (the top level repeats pitch for
        compatibility); ``actuator_loops`` the loop broken at each engine's gimbal;
        ``conventions`` how to read every margin (:data:`MARGIN_CONVENTIONS`).
        """
        rec = self._axis_record()
        if self.axes:
            rec["pitch"] = self._axis_record()
            for name, a in self.axes.items():
                rec[name] = a._axis_record()
        if self.actuator_loops:
            rec["actuator_loops"] = [a.to_dict() for a in self.actuator_loops]
        rec["conventions"] = MARGIN_CONVENTIONS
        return rec

    def _axis_record(self) -> dict:
        rec = self._loop_record()
        rec["paper_convention"] = None if self.paper is None else self.paper._loop_record()
        return rec

    def _loop_record(self) -> dict:
        fl = self.flexible
        return {
            "axis": self.axis,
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
            **readable_margins(fl),
            "disk_margin": None if self.disk is None else self.disk.to_dict(),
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


def _channel_models(lin: TrajectoryLinearization, axis: str) -> tuple:
    if axis not in AXES:
        raise ValueError(f"axis must be one of {AXES}, got {axis!r}")
    return getattr(lin, axis)


def _rigid_channel(model: LinearModel, axis: str) -> LinearModel:
    """The channel model without its bending modes (slosh kept, as the pitch rigid loop)."""
    from flexlv.analysis.linearize import pitch_channel, yaw_channel

    if axis == "pitch":
        return pitch_channel(model, ())
    if axis == "yaw":
        return yaw_channel(model, ())
    return model


def analyze_loops(lin: TrajectoryLinearization, ctrl: ChannelController,
                  elements: LoopElements = LoopElements(), *, step_t_final_s: float = 10.0,
                  schedule: Callable[[float], ChannelController] | None = None,
                  axis: str = "pitch", along: bool = True) -> LoopAnalysis:
    """Margins and responses of one channel's loop with ``ctrl`` on every model of ``lin``.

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
    axis : {"pitch", "yaw", "roll"}, optional
        The channel (default ``"pitch"``): its models ``lin.pitch`` / ``lin.yaw`` /
        ``lin.roll``; the design point is the pitch channel's (the most unstable rigid
        pitch dynamics), the same time for the three.
    along : bool, optional
        Judge the loop at every time of ``lin`` (default True); False: the design point
        only (``along_trajectory`` empty).

    Returns
    -------
    LoopAnalysis
        ``paper`` is None (see :func:`analyze` for both conventions).
    """
    models = _channel_models(lin, axis)
    d = lin.design_index
    flex_model = models[d]
    rigid_model = _rigid_channel(flex_model, axis)
    L_f = open_loop(flex_model, ctrl, elements)
    L_r = open_loop(rigid_model, ctrl, elements)
    m_f, disk = loop_and_disk_margins(L_f)
    m_r = loop_margins(L_r)
    # natural frequency of each mode of the channel's plane: xi_rate' = -w^2 xi + ...
    omegas = [float(np.sqrt(-flex_model.A[i + 1, i])) for i, name in
              enumerate(flex_model.states) if name.startswith("xi") and "_" not in name]
    peaks = tuple(peak_gain_db(L_f, w) for w in omegas)
    points = []
    for k, t in enumerate(lin.times if along else ()):
        c_k = ctrl if schedule is None else schedule(float(t))
        L_k = open_loop(models[k], c_k, elements)
        # a lighter base grid along the flight: the bands around the lightly damped roots
        # keep their refinement, the crossings are still refined by brentq
        grid = frequency_grid(L_k, n=3000)
        m, dk = loop_and_disk_margins(L_k, grid)
        points.append(TrajectoryPoint(t_s=float(t), closed_loop_stable=bool(m.closed_loop_stable),
                                     worst_gain_margin_db=_worst_gain_margin(m),
                                     phase_margin_deg=float(m.phase_margin_deg),
                                     readable=readable_margins(m), disk_alpha=dk.alpha))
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
        along_trajectory=tuple(points), loop_rigid=L_r, loop_flexible=L_f, step_t_s=t,
        step_rigid=np.asarray(y_r).ravel(), step_flexible=np.asarray(y_f).ravel(), axis=axis,
        disk=disk)


def analyze(vehicle, bending_filter: BendingFilter | str = "elliptic", *,
            with_actuator: bool = False, linearization: TrajectoryLinearization | None = None,
            actuator_loops: bool = True, axes: tuple[str, ...] = AXES) -> LoopAnalysis:
    """Loop analysis of a vehicle's controller with a bending filter (one entry point): the
    pitch, yaw and roll loops as they fly, with the paper's convention beside each, and the
    loop broken at each engine's gimbal.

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
    actuator_loops : bool, optional
        Also break the loop at each engine's gimbal command, the other loops closed
        (:func:`actuator_loop_margins`, flight loop at the design point; default True).
    axes : tuple of str, optional
        The channels analysed besides pitch (default all three, :data:`AXES`; pitch is
        always analysed).

    Returns
    -------
    LoopAnalysis
        The pitch analysis; ``axes["yaw"]`` and ``axes["roll"]`` the other channels (roll
        without a bending filter, as it flies), ``actuator_loops`` the per-gimbal margins.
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
    out = {}
    for axis in AXES:
        if axis != "pitch" and axis not in axes:
            continue
        ctrl = vehicle_channel_controller(vf, axis, bf, lin.design_time)
        ch = vf.control.roll if axis == "roll" else vf.control.pitch_yaw

        def schedule(t: float, axis: str = axis) -> ChannelController:
            return vehicle_channel_controller(vf, axis, bf, t)

        sched = schedule if ch.schedule_time_s is not None else None
        # the paper's convention (the comparison with the paper) along the flight for
        # pitch; yaw and roll at the design point (the flight loop judges every time)
        paper = analyze_loops(lin, ctrl, LoopElements(), schedule=sched, axis=axis,
                              along=axis == "pitch")
        flight = analyze_loops(lin, ctrl, flight_loop_elements(vf), schedule=sched, axis=axis)
        out[axis] = replace(flight, paper=paper)
    loops: tuple = ()
    if actuator_loops and lin.engine_model is not None:
        loops = actuator_loop_margins(v, lin, bf, flight_loop_elements(vf))
    return replace(out["pitch"], axes={a: out[a] for a in ("yaw", "roll") if a in out},
                   actuator_loops=loops)


@dataclass(frozen=True)
class ActuatorLoop:
    """Margins with the loop broken at one gimbal command, every other loop closed.

    Attributes
    ----------
    input : str
        The gimbal angle broken (``mu{i}_rad`` / ``eta{i}_rad``, engine ``i`` from 0).
    engine : int
        Engine number, from 1 (the file's ``[[propulsion.engines]]`` order).
    margins : LoopMargins
        Margins of the loop broken there (its closed loop is the whole vehicle's).
    disk : DiskMargin
        Balanced disk margin of the same loop.
    """

    input: str
    engine: int
    margins: LoopMargins = field(repr=False)
    disk: DiskMargin = field(repr=False)

    def to_dict(self) -> dict:
        """JSON-able record (``margins.json`` ``actuator_loops``)."""
        return {"input": self.input, "engine": self.engine,
                "closed_loop_stable": bool(self.margins.closed_loop_stable),
                **readable_margins(self.margins), "disk_margin": self.disk.to_dict()}


def _servo_mimo(model: LinearModel, wn: float, zeta: float) -> tuple[np.ndarray, ...]:
    """``(A, B, C)`` of a model whose inputs are gimbal angles with a second-order servo
    ``wn``, ``zeta`` in front of each (inputs: the commands)."""
    A, B, C = (np.asarray(m, float) for m in (model.A, model.B, model.C))
    n, m = A.shape[0], B.shape[1]
    Aa = np.zeros((n + 2 * m, n + 2 * m))
    Aa[:n, :n] = A
    Aa[:n, n:n + m] = B
    Aa[n:n + m, n + m:] = np.eye(m)
    Aa[n + m:, n:n + m] = -wn**2 * np.eye(m)
    Aa[n + m:, n + m:] = -2.0 * zeta * wn * np.eye(m)
    Ba = np.zeros((n + 2 * m, m))
    Ba[n + m:, :] = wn**2 * np.eye(m)
    E = model.E
    if E is not None:  # tail-wags-dog: the plant feels each servo's acceleration
        e = np.asarray(E, float)
        Aa[:n, n:n + m] += -wn**2 * e
        Aa[:n, n + m:] += -2.0 * zeta * wn * e
        Ba[:n, :] += wn**2 * e
    return Aa, Ba, np.hstack([C, np.zeros((C.shape[0], 2 * m))])


def _three_channel_controller(ctrls: dict, allocation: np.ndarray, elements: LoopElements
                              ) -> control.StateSpace:
    """Measured (roll, pitch, yaw, p, q, r) -> gimbal commands ``-G^+ F_c K_c y_c`` of the
    three channels (the flight computer's law; discrete for a discrete ``elements``)."""
    blocks = []
    for axis in ("roll", "pitch", "yaw"):
        ctrl = ctrls[axis]
        if elements.discrete:
            dt = float(elements.sample_time_s)
            k = control.series(_digital_feedback_gains(ctrl, dt),
                               digital_filter(ctrl.bending_filter, dt))
        else:
            k = control.series(_feedback_gains(ctrl),
                               control.ss(ctrl.bending_filter.to_control()), elements.system())
        blocks.append(k)
    K = control.append(*blocks)  # inputs (th0, w0, th1, w1, th2, w2) -> (v0, v1, v2)
    perm = np.zeros((6, 6))
    for c in range(3):
        perm[2 * c, c] = 1.0
        perm[2 * c + 1, 3 + c] = 1.0
    return control.ss(K.A, K.B @ perm, -np.asarray(allocation) @ K.C,
                      -np.asarray(allocation) @ K.D @ perm, K.dt)


def actuator_loop_margins(vehicle, lin: TrajectoryLinearization,
                          bending_filter: BendingFilter | str,
                          elements: LoopElements | None = None) -> tuple[ActuatorLoop, ...]:
    """Margins at the design point with the loop broken at each gimbal command in turn,
    the other gimbals and the three channels' loops closed (loop-at-a-time margins of a
    multi-engine vehicle; the channel margins break the loop at a virtual command, which
    moves every engine at once).

    The plant is :attr:`TrajectoryLinearization.engine_model` (the three channels coupled,
    one input per gimbal angle); each gimbal gets the vehicle's servo and the flight
    computer's hold when ``elements`` is discrete; the controller is the flight computer's
    law of the three channels (pitch and yaw with ``bending_filter``, roll without) and
    its allocation ``G^+``. Broken at gimbal ``j``: ``L_j = -T_j`` with ``T_j`` the
    transfer from a signal injected at the plant's input ``j`` to the controller's command
    ``j``.

    Parameters
    ----------
    vehicle : Vehicle
        The prepared vehicle (gains, allocation, servo, rate).
    lin : TrajectoryLinearization
        Its models (``engine_model`` at the design point).
    bending_filter : BendingFilter or str
        Filter of the pitch and yaw channels.
    elements : LoopElements, optional
        Default :func:`flight_loop_elements` (the loop as it flies); ``LoopElements()``
        for the paper's convention.

    Returns
    -------
    tuple of ActuatorLoop
        One per gimbal angle, in the model's input order.
    """
    from flexlv.model.prepared import as_vehicle

    v = as_vehicle(vehicle)
    vf = v.file
    el = flight_loop_elements(vf) if elements is None else elements
    bf = v.filter(bending_filter)
    model = lin.engine_model
    if model is None:
        raise ValueError("the linearisation carries no engine_model")
    ctrls = {a: vehicle_channel_controller(vf, a, bf, lin.design_time) for a in AXES}
    K = _three_channel_controller(ctrls, v.flight_computer(bf).allocation, el)
    rows = list(range(6))  # measured attitude (3) and rates (3)
    if el.discrete:
        dt = float(el.sample_time_s)
        A, B, C = _servo_mimo(model, el.actuator_wn_rad_s, el.actuator_zeta)
        Phi, G0, _ = zoh_discretize(A, B, dt, 0.0)
        P = control.ss(Phi, G0, C[rows], np.zeros((6, B.shape[1])), dt)
    else:
        if el.actuator_wn_rad_s:
            A, B, C = _servo_mimo(model, el.actuator_wn_rad_s, el.actuator_zeta)
        else:
            A, B, C = model.A, model.B, model.C
        P = control.ss(A, B, np.asarray(C)[rows], np.zeros((6, np.shape(B)[1])))
    G = control.series(P, K)  # plant input -> controller command
    Ag, Bg, Cg, Dg = (np.asarray(m, float) for m in (G.A, G.B, G.C, G.D))
    if np.any(Dg != 0.0):
        raise ValueError("the plant must be strictly proper")
    out = []
    for j, name in enumerate(model.inputs):
        keep = np.ones(Bg.shape[1])
        keep[j] = 0.0
        Aj = Ag + Bg @ np.diag(keep) @ Cg
        Lj = control.ss(Aj, Bg[:, j:j + 1], -Cg[j:j + 1], 0.0, G.dt)
        grid = frequency_grid(Lj, n=4000)
        m, dk = loop_and_disk_margins(Lj, grid)
        out.append(ActuatorLoop(input=name, engine=j // 2 + 1, margins=m, disk=dk))
    return tuple(out)
