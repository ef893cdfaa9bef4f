"""The attitude loop: the paper's PID-type controller with a bending filter,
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
  point (tests/control/test_loop_analysis.py).
* **paper**: the paper's convention: the gimbal follows the command, the loop and the
  filter are continuous, no hold.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import control
import numpy as np

from flexlv.linear.linearize import LinearModel
from flexlv.model.filters import BendingFilter, filter_by_name, no_filter
from flexlv.model.scheduled_filters import SampledFilter, ScheduledFilter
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
    flight time ``t_s`` [s] (scheduled gains interpolated as the flight computer does; a
    scheduled filter as the sections it flies then,
    :meth:`~flexlv.model.scheduled_filters.ScheduledFilter.filter_at`).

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
    if isinstance(bf, ScheduledFilter):
        bf = bf.filter_at(t_s, 1.0 / vf.control.flight_computer_rate_hz)
    c = vf.control.pitch_yaw
    ts = c.times()

    def at(name: str) -> float:
        return float(np.interp(t_s, ts, c.table(name)))

    return ChannelController(k_att=at("attitude_gain_deg_per_rad") * DEG,
                             k_int=at("integral_ratio_per_s"),
                             k_rate=at("rate_gain_deg_per_rad_s") * DEG, bending_filter=bf)


def pitch_gain_table(vf, bending_filter: BendingFilter | str, times_s) -> np.ndarray:
    """``(k_att, k_int, k_rate)`` of the pitch/yaw law at each time, as the flight
    computer interpolates its schedule: the gains the batched loops close.

    Parameters
    ----------
    vf : VehicleFile
        Validated vehicle file.
    bending_filter : BendingFilter or str
        The filter (carried by the controller record).
    times_s : array_like
        Flight times [s].
    """
    return np.array([[c.k_att, c.k_int, c.k_rate] for c in
                     (vehicle_pitch_controller(vf, bending_filter, float(t))
                      for t in np.asarray(times_s, float))]).reshape(-1, 3)


def vehicle_channel_controller(vf, axis: str, bending_filter: BendingFilter | str = "elliptic",
                               t_s: float = 0.0) -> ChannelController:
    """The controller of one channel of a vehicle file at flight time ``t_s`` [s]: pitch
    and yaw fly ``[control.pitch_yaw]`` with the bending filter, roll flies
    ``[control.roll]`` without one (the flight computer's layout,
    :func:`flexlv.model.filters.flight_computer_sos`).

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


def actuated_plant(model: LinearModel, elements: LoopElements) -> tuple[np.ndarray, ...]:
    """``(A, B, C)`` of the channel model with the continuous servo in front (input:
    gimbal command [rad]; outputs: the model's).

    Parameters
    ----------
    model : LinearModel
        Channel model (input: gimbal angle [rad]).
    elements : LoopElements
        The loop's elements; ``actuator_wn_rad_s`` 0 leaves the model as it is.
    """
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


def zoh_discretize(A: np.ndarray, B: np.ndarray, dt_s: float, delay_s: float = 0.0,
                   expm: Callable[[np.ndarray], np.ndarray] | None = None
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
    expm : callable, optional
        Matrix exponential of a stack (default :func:`expm_batched`).

    Returns
    -------
    Phi, G0, G1 : ndarray
        ``(..., n, n)``, ``(..., n, 1)``, ``(..., n, 1)``; ``G1`` is zero without delay.
    """
    expm = expm_batched if expm is None else expm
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
    A, B, C = actuated_plant(model, elements)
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
    return _digital_filter(bending_filter, float(dt_s))


@functools.lru_cache(maxsize=32)
def _digital_filter(bending_filter: BendingFilter, dt_s: float) -> control.StateSpace:
    # analyze closes the same filter at every time (hundreds of models): built once per
    # filter and period; the system is never modified in place (python-control's
    # interconnections return new systems)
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


def digital_feedback_gains(ctrl: ChannelController, dt_s: float) -> control.StateSpace:
    """``K_PI(z) theta_m + K_rate q_m`` of the flight computer (Tustin integral
    ``I_k = I_{k-1} + dt/2 (e_k + e_{k-1})``) as a 2-input discrete state space: state
    ``v_{k+1} = v_k + dt theta_k``, ``I_k = v_k + dt/2 theta_k``.

    Parameters
    ----------
    ctrl : ChannelController
        The channel's gains.
    dt_s : float
        Flight-computer period [s].
    """
    k_att, k_int, dt = ctrl.k_att, ctrl.k_int, dt_s
    return control.ss([[1.0]], [[dt, 0.0]], [[k_att * k_int]],
                      [[k_att * (1.0 + 0.5 * k_int * dt), ctrl.k_rate]], dt)


def feedback_gains(ctrl: ChannelController) -> control.StateSpace:
    """``K_PI(s) theta_m + K_rate q_m`` as a 2-input state space (integrator state).

    Parameters
    ----------
    ctrl : ChannelController
        The channel's gains.
    """
    return control.ss([[0.0]], [[1.0, 0.0]], [[ctrl.k_att * ctrl.k_int]],
                      [[ctrl.k_att, ctrl.k_rate]])


def _measured(model: LinearModel) -> control.StateSpace:
    """Command -> (measured attitude, measured rate) of a channel model."""
    rows = [0, 2]
    return control.ss(model.A, model.B, model.C[rows], model.D[rows])


def filter_at_model(bending_filter: BendingFilter, t_s: float) -> BendingFilter:
    """The filter a loop at time ``t_s`` [s] flies: a scheduled filter taken at one time
    (:class:`~flexlv.model.scheduled_filters.SampledFilter`, as a controller built at
    another time carries it) is taken again at ``t_s``, the time of the model it closes
    around, as the flight computer flies it; any other filter as it is. So
    :func:`open_loop` and :func:`closed_loop` (``analyze``) judge each analysed time with
    that time's sections, whether or not the gains are scheduled (docs/decisions.md #90).

    Parameters
    ----------
    bending_filter : BendingFilter
        The controller's filter.
    t_s : float
        The model's time [s].
    """
    f = bending_filter
    if isinstance(f, SampledFilter) and f.schedule is not None and float(t_s) != f.t_s:
        return f.schedule.filter_at(float(t_s), f.dt_s)
    return f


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
        Channel controller (gains and bending filter; a scheduled filter at the model's
        time, :func:`filter_at_model`).
    elements : LoopElements, optional
        Actuator, delay and sampling elements of the loop (default: none).
    """
    bf = filter_at_model(ctrl.bending_filter, model.t)
    if elements.discrete:
        dt = float(elements.sample_time_s)
        P = _discrete_plant(model, elements)
        P = control.ss(P.A, P.B, P.C[[0, 2]], P.D[[0, 2]], dt)
        return control.series(digital_filter(bf, dt), P,
                              digital_feedback_gains(ctrl, dt))
    F = control.ss(bf.to_control())
    return control.series(F, elements.system(), _measured(model), feedback_gains(ctrl))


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
        Channel controller (gains and bending filter; a scheduled filter at the model's
        time, :func:`filter_at_model`).
    elements : LoopElements, optional
        Actuator, delay and sampling elements of the loop (default: none).
    """
    bf = filter_at_model(ctrl.bending_filter, model.t)
    if elements.discrete:
        dt = float(elements.sample_time_s)
        k = ctrl.k_att * (1.0 + 0.5 * ctrl.k_int * dt)
        law = control.ss([[1.0]], [[dt, -dt, 0.0]], [[ctrl.k_att * ctrl.k_int]],
                         [[k, -k, -ctrl.k_rate]], dt)
        c = control.series(law, digital_filter(bf, dt))
        P = _discrete_plant(model, elements)
    else:
        law = control.ss([[0.0]], [[1.0, -1.0, 0.0]], [[ctrl.k_att * ctrl.k_int]],
                         [[ctrl.k_att, -ctrl.k_att, -ctrl.k_rate]])
        F = control.ss(bf.to_control())
        c = control.series(law, F, elements.system())
        P = control.ss(model.A, model.B, model.C, model.D)
    controller = control.ss(c.A, c.B, c.C, c.D, c.dt, inputs=["r", "th_m", "q_m"],
                            outputs=["u"], name="controller")
    plant = control.ss(P.A, P.B, P.C, P.D, P.dt, inputs=["u"],
                       outputs=["th_m", "th_true", "q_m"], name="plant")
    return control.interconnect([controller, plant], inputs=["r"], outputs=["th_true"])


