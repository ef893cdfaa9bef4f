"""The flight loop closed around many frozen-time models at once: the dispersions of the
modal frequencies and shapes applied exactly to the channel models, the discrete closed-loop
matrices (servo and hold, the flight computer's law and Tustin filter sections) stacked
over times and corners, and their eigenvalues (batched ``numpy.linalg.eigvals``).

The machinery of the linear robustness search, the screen and the requirement table; the
stability of its eigenvalues is judged by :mod:`flexlv.control.stability`.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from flexlv.control.loops import (
    LoopElements,
    actuated_plant,
    digital_filter,
    zoh_discretize,
)
from flexlv.core.eigen import expm_stack, spectral_radii
from flexlv.linear.linearize import LinearModel
from flexlv.model.filters import BendingFilter
from flexlv.model.scheduled_filters import ScheduledFilter
from flexlv.model.structure import mode_labels

#: Channels analysed, with the plane of their bending modes.
CHANNELS = ("pitch", "yaw")


def mode_numbers_from_planes(planes: Sequence[str]) -> tuple[int, ...]:
    """Bending mode number of each mode index: the k-th mode of a plane is mode number k.

    Parameters
    ----------
    planes : sequence of str
        Plane ("y"/"z") of each mode of the vehicle record (``ModeSet.planes``).

    Returns
    -------
    tuple of int
        1-based mode number per mode index, e.g. ``("y", "z", "y", "z") -> (1, 1, 2, 2)``.
    """
    return tuple(int(label[1:]) for label in mode_labels(tuple(planes)))


def corner_signs(n_mode_numbers: int) -> np.ndarray:
    """Signs of the ``2^(2 n)`` corners of the paper's dispersion box.

    Parameters
    ----------
    n_mode_numbers : int
        Number n of bending mode numbers dispersed (modes per plane).

    Returns
    -------
    ndarray (2^(2 n), 2 n)
        Columns ``0..n-1``: sign of the frequency factor of mode numbers 1..n; columns
        ``n..2n-1``: sign of their shape factor (+1 / -1).
    """
    n = int(n_mode_numbers)
    return np.array(list(itertools.product((1.0, -1.0), repeat=2 * n)), float).reshape(
        -1, 2 * n)


def corner_scales(signs: np.ndarray, level: float, mode_numbers: Sequence[int]
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Per-mode-index scale factors of corners at spread ``level`` (a fraction).

    Parameters
    ----------
    signs : ndarray (n_corners, 2 n)
        From :func:`corner_signs`.
    level : float
        Spread X [-]: every factor is ``1 +- X``.
    mode_numbers : sequence of int
        Mode number of each mode index (:func:`mode_numbers_from_planes`).

    Returns
    -------
    omega_scale, shape_scale : ndarray (n_corners, n_modes)
        Factors on ``mode_omega`` and on ``phi/sigma_nozzle/sensor`` of each mode index.
    """
    signs = np.atleast_2d(np.asarray(signs, float))
    n = signs.shape[1] // 2
    idx = np.asarray(mode_numbers, int) - 1
    if idx.size and (idx.min() < 0 or idx.max() >= n):
        raise ValueError(f"mode numbers {tuple(mode_numbers)} outside 1..{n}")
    return 1.0 + level * signs[:, idx], 1.0 + level * signs[:, n + idx]


def _modal_positions(model: LinearModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mode index, coordinate and rate state positions of the modes in a channel model."""
    ks, ix, ir = [], [], []
    for i, name in enumerate(model.states):
        if name.startswith("xi") and not name.endswith("_rate"):
            k = int(name[2:]) - 1
            ks.append(k)
            ix.append(i)
            ir.append(model.states.index(f"xi{k + 1}_rate"))
    return np.array(ks, int), np.array(ix, int), np.array(ir, int)


def disperse_matrices(A: np.ndarray, B: np.ndarray, C: np.ndarray, positions, f: np.ndarray,
                      s: np.ndarray, zeta: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batched dispersion of channel matrices ``(..., n, n)`` etc.; ``f``, ``s`` of shape
    ``(..., n_modes_vehicle)`` broadcast against the leading axes.

    Parameters
    ----------
    A, B, C : ndarray
        Channel state, input and output matrices, stacked on leading axes.
    positions : tuple of ndarray
        The modal positions (mode number index, xi row, xi-rate row) of the channel.
    f, s : ndarray
        Frequency and shape scales [-] of each mode number.
    zeta : ndarray, optional
        Scale [-] on every mode's damping ratio, shaped as ``f[..., 0]`` (default none):
        ``-2 zeta omega`` becomes ``-2 (z zeta) (f omega)``, as
        :func:`flexlv.campaigns.factors.apply_factors` disperses ``mode_zeta``.
    """
    ks, ix, ir = positions
    A, B, C = A.copy(), B.copy(), C.copy()
    for j in range(ks.size):
        k, i, r = ks[j], ix[j], ir[j]
        sk, fk = s[..., k], f[..., k]
        w2 = A[..., r, i].copy()  # -omega^2 (the generalised force does not depend on xi)
        c = A[..., r, r].copy()  # -2 zeta omega
        A[..., :, i] *= sk[..., None]
        A[..., :, r] *= sk[..., None]
        A[..., r, :] *= sk[..., None]
        A[..., i, r] = 1.0  # xi' = xi_rate (scaled twice above: restore)
        A[..., r, i] = w2 * fk**2
        A[..., r, r] = c * fk if zeta is None else c * fk * zeta
        B[..., r, :] *= sk[..., None]
        C[..., :, i] *= sk[..., None]
        C[..., :, r] *= sk[..., None]
    return A, B, C


def disperse_channel(model: LinearModel, omega_scale: Sequence[float],
                     shape_scale: Sequence[float], zeta_scale: float | None = None
                     ) -> LinearModel:
    """A channel model with its modal frequencies and mode shapes dispersed.

    Parameters
    ----------
    model : LinearModel
        Pitch or yaw channel (:func:`flexlv.linear.linearize.pitch_channel`), linearised
        about zero bending deflection.
    omega_scale, shape_scale : sequence of float
        Factor of each mode index of the vehicle on its natural frequency and on its mode
        shape (``phi`` and ``sigma`` at the nozzle and the sensor) [-].
    zeta_scale : float, optional
        Factor on every mode's damping ratio [-] (default none).

    Returns
    -------
    LinearModel
        The model the same linearisation gives for the dispersed vehicle record.
    """
    A, B, C = disperse_matrices(np.asarray(model.A, float), np.asarray(model.B, float),
                        np.asarray(model.C, float), _modal_positions(model),
                        np.asarray(omega_scale, float), np.asarray(shape_scale, float),
                        None if zeta_scale is None else np.float64(zeta_scale))
    return LinearModel(t=model.t, A=A, B=B, C=C, D=model.D, states=model.states,
                       inputs=model.inputs, outputs=model.outputs)


@dataclass(frozen=True)
class LoopStack:
    """Nominal channel models along the trajectory, stacked, and the loop's fixed parts."""

    A: np.ndarray  # (T, n, n), servo included
    B: np.ndarray  # (T, n, 1)
    C: np.ndarray  # (T, 3, n)
    positions: tuple
    k_att: np.ndarray  # (T,)
    k_int: np.ndarray
    k_rate: np.ndarray
    # (Af, Bf, Cf, Df) of the digital filter; a scheduled filter's are per time, with a
    # leading time axis (T, ...): the sections flown at each model's time
    filt: tuple
    dt: float
    delay: float


def stack_loops(models: Sequence[LinearModel], elements: LoopElements, gains: np.ndarray,
                bf: BendingFilter) -> LoopStack:
    """The flight loops of ``models`` (one per time) stacked for batched closure.

    Parameters
    ----------
    models : sequence of LinearModel
        Channel models along the flight (same states).
    elements : LoopElements
        The discrete loop's elements (servo, hold, computation delay).
    gains : ndarray (T, 3)
        ``k_att``, ``k_int``, ``k_rate`` at each time.
    bf : BendingFilter
        The filter, run as its Tustin sections; a
        :class:`~flexlv.model.scheduled_filters.ScheduledFilter` as the sections it flies at each
        model's time (:func:`sections_state_space`, per time).
    """
    abc = [actuated_plant(m, elements) for m in models]
    dt = float(elements.sample_time_s)
    if isinstance(bf, ScheduledFilter):
        per_time = [sections_state_space(bf.sos_at(float(m.t), dt)) for m in models]
        filt = tuple(np.stack([f[k] for f in per_time]) for k in range(4))
    else:
        F = digital_filter(bf, dt)
        filt = tuple(np.asarray(x, float) for x in (F.A, F.B, F.C, F.D))
    return LoopStack(A=np.stack([a for a, _, _ in abc]), B=np.stack([b for _, b, _ in abc]),
                  C=np.stack([c for _, _, c in abc]), positions=_modal_positions(models[0]),
                  k_att=gains[:, 0], k_int=gains[:, 1], k_rate=gains[:, 2],
                  filt=filt, dt=dt, delay=float(elements.computation_delay_s))


def sections_state_space(sos: np.ndarray) -> tuple[np.ndarray, ...]:
    """``(A, B, C, D)`` of a cascade of discrete sections as the flight computer runs them
    (direct form II transposed, :func:`flexlv.core.flight_computer.sos_step`): section
    ``k`` with ``(b0, b1, b2, 1, a1, a2)`` has ``y = b0 u + s1``, ``s1' = b1 u - a1 y +
    s2``, ``s2' = b2 u - a2 y`` (one state for a first-order section, ``b2 = a2 = 0``),
    its ``y`` the next section's ``u``.

    Parameters
    ----------
    sos : ndarray (n_sec, 6)
        Sections normalised to ``a0 = 1``.
    """
    A, B, C, D = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
    for sec in np.asarray(sos, float):
        b0, b1, b2, a1, a2 = sec[0], sec[1], sec[2], sec[4], sec[5]
        if b2 == 0.0 and a2 == 0.0:
            As, Bs = np.array([[-a1]]), np.array([[b1 - a1 * b0]])
            Cs = np.array([[1.0]])
        else:
            As = np.array([[-a1, 1.0], [-a2, 0.0]])
            Bs = np.array([[b1 - a1 * b0], [b2 - a2 * b0]])
            Cs = np.array([[1.0, 0.0]])
        Ds = np.array([[b0]])
        # series: u -> (A, B, C, D) -> (As, Bs, Cs, Ds)
        n, m = A.shape[0], As.shape[0]
        A = np.block([[A, np.zeros((n, m))], [Bs @ C, As]])
        B = np.vstack([B, Bs @ D])
        C = np.hstack([Ds @ C, Cs])
        D = Ds @ D
    return A, B, C, D


def closed_loop_matrices(st: LoopStack, A: np.ndarray, B: np.ndarray, C: np.ndarray,
                         expm: Callable[[np.ndarray], np.ndarray] | None = None
                         ) -> np.ndarray:
    """Discrete closed-loop matrices ``(..., N, N)`` of the flight loop around plants
    ``(..., T, n, n)`` (servo included), state ``[x, v, x_f (, u_prev)]``.

    ``v`` is the Tustin integral's accumulator (``v_{k+1} = v_k + dt e_k``,
    ``I_k = v_k + dt/2 e_k``, ``e = -theta_m``), ``x_f`` the filter's state; the command
    ``u_k = C_f x_f + D_f raw_k`` with ``raw = K_att (e + k_int I) - K_rate q_m`` is held
    from ``t_k + delay``.

    Parameters
    ----------
    st : LoopStack
        The stacked loops (gains, filter, sampling).
    A, B, C : ndarray
        The (possibly dispersed) servo-actuated plants, stacked.
    expm : callable, optional
        Matrix exponential of a stack for the hold (default
        :func:`flexlv.control.loops.expm_batched`; :func:`expm_each` judges each matrix
        alone).
    """
    dt = st.dt
    Phi, G0, G1 = zoh_discretize(A, B, dt, st.delay, expm=expm)
    Af = st.filt[0]
    lead = A.shape[:-2]
    ka, ki, kr = st.k_att, st.k_int, st.k_rate  # (T,) broadcast on the time axis
    c_th, c_q = C[..., 0, :], C[..., 2, :]
    Gx = -(ka * (1.0 + 0.5 * ki * dt))[..., None] * c_th - kr[..., None] * c_q  # (..., na)
    Gv = np.broadcast_to(ka * ki, lead)  # (...,)
    if Af.ndim == 3 and Af.shape[0] != lead[-1]:  # a scheduled filter: per time (T, ...)
        raise ValueError(f"the scheduled filter's sections are given at {Af.shape[0]} "
                         f"times, the plants at {lead[-1]}: subset the filter with them")
    return _closed_loop_rows(Phi, G0, G1, Gx, Gv, c_th, st, lead)


def _closed_loop_rows(Phi: np.ndarray, G0: np.ndarray, G1: np.ndarray, Gx: np.ndarray,
                      Gv: np.ndarray, c_th: np.ndarray, st: LoopStack, lead: tuple
                      ) -> np.ndarray:
    """The rows of :func:`closed_loop_matrices`, the filter's matrices on the plants' time
    axis: a scheduled filter's per time, a fixed one's as one time broadcast to all (the
    same products, so the same bits as a fixed filter written alone)."""
    Af, Bf, Cf, Df = (x if x.ndim == 3 else x[None] for x in st.filt)
    dt = st.dt
    na, nfl = Phi.shape[-1], Af.shape[-1]
    d = Df[:, 0, 0]  # (T,)
    has_prev = st.delay > 0.0
    N = na + 1 + nfl + (1 if has_prev else 0)
    M = np.zeros((*lead, N, N))
    iv, f0 = na, na + 1
    u_x, u_v = d[:, None] * Gx, d * Gv
    u_f = np.broadcast_to(Cf[:, 0, :], (*lead, nfl))
    bf = Bf[:, :, 0]  # (T, nfl)
    Gu = G0[..., :, 0]
    M[..., :na, :na] = Phi + Gu[..., :, None] * u_x[..., None, :]
    M[..., :na, iv] = Gu * u_v[..., None]
    M[..., :na, f0:f0 + nfl] = Gu[..., :, None] * u_f[..., None, :]
    M[..., iv, :na] = -dt * c_th
    M[..., iv, iv] = 1.0
    M[..., f0:f0 + nfl, :na] = bf[:, :, None] * Gx[..., None, :]
    M[..., f0:f0 + nfl, iv] = bf * Gv[..., None]
    M[..., f0:f0 + nfl, f0:f0 + nfl] = Af
    if has_prev:
        ip = N - 1
        M[..., :na, ip] = G1[..., :, 0]
        M[..., ip, :na] = u_x
        M[..., ip, iv] = u_v
        M[..., ip, f0:f0 + nfl] = u_f
    return M


def closed_loop_eigenvalues(models: Sequence[LinearModel], bending_filter: BendingFilter,
                            elements: LoopElements, gains: np.ndarray,
                            omega_scale: np.ndarray | None = None,
                            shape_scale: np.ndarray | None = None) -> np.ndarray:
    """Eigenvalues ``z`` of the discrete flight loop closed around each model.

    Parameters
    ----------
    models : sequence of LinearModel
        Channel models (same states) along the trajectory, T of them.
    bending_filter : BendingFilter
        The filter (run as its Tustin sections at the flight-computer rate).
    elements : LoopElements
        A discrete loop (:func:`flexlv.control.loops.flight_loop_elements`).
    gains : ndarray (T, 3)
        ``k_att`` [rad/rad], ``k_int`` [1/s], ``k_rate`` [rad/(rad/s)] at each time.
    omega_scale, shape_scale : ndarray (n_corners, n_modes), optional
        Dispersions (:func:`corner_scales`); default: the nominal models.

    Returns
    -------
    ndarray (n_corners, T, N) complex
        Closed-loop eigenvalues (judged by :func:`flexlv.control.stability.classify_roots`:
        unstable when some ``ln|z| / dt`` exceeds the neutral tolerance).
    """
    if not elements.discrete:
        raise ValueError("closed_loop_eigenvalues needs a discrete (flight) loop")
    st = stack_loops(models, elements, np.asarray(gains, float), bending_filter)
    return eigenvalues_of_stack(st, omega_scale, shape_scale)


def eigenvalues_of_stack(st: LoopStack, f: np.ndarray | None = None,
                         s: np.ndarray | None = None, zeta: np.ndarray | None = None
                         ) -> np.ndarray:
    """Closed-loop eigenvalues (corners, T, N) of a stack, with the modal scales ``f``
    (frequencies) and ``s`` (shapes) of each corner (default: the nominal models).

    Parameters
    ----------
    st : LoopStack
        The stacked loops (:func:`stack_loops`).
    f, s : ndarray (corners, n_modes), optional
        Frequency and shape scales [-].
    zeta : ndarray (corners,), optional
        Scale on every mode's damping ratio [-] (default none).
    """
    nk = int(max(st.positions[0].max(initial=-1) + 1, 1))
    if f is None:
        f = np.ones((1, nk))
    if s is None:
        s = np.ones_like(f)
    f = np.asarray(f, float)[:, None, :]
    s = np.asarray(s, float)[:, None, :]
    A, B, C = disperse_matrices(np.broadcast_to(st.A, (f.shape[0], *st.A.shape)),
                        np.broadcast_to(st.B, (f.shape[0], *st.B.shape)),
                        np.broadcast_to(st.C, (f.shape[0], *st.C.shape)), st.positions, f, s,
                        None if zeta is None else np.asarray(zeta, float)[:, None])
    return np.linalg.eigvals(closed_loop_matrices(st, A, B, C))


def expm_each(M: np.ndarray) -> np.ndarray:
    """Matrix exponentials of a stack ``(..., n, n)``, each matrix from its own entries
    (balanced, scaled and squared alone: :func:`flexlv.core.eigen.expm_stack`), so that a
    matrix's result does not depend on the others batched with it.

    Parameters
    ----------
    M : ndarray (..., n, n)
    """
    M = np.asarray(M, float)
    n = M.shape[-1]
    return expm_stack(np.ascontiguousarray(M.reshape(-1, n, n))).reshape(M.shape)


def spectral_radius(M: np.ndarray) -> np.ndarray:
    """Largest eigenvalue modulus of each matrix of a stack ``(..., N, N)`` (compiled QR,
    :func:`flexlv.core.eigen.spectral_radii`; a matrix on which it does not converge by
    ``numpy.linalg.eigvals``), each matrix from its own entries.

    Parameters
    ----------
    M : ndarray (..., N, N)

    Returns
    -------
    ndarray (...)
    """
    M = np.asarray(M, float)
    n = M.shape[-1]
    flat = np.ascontiguousarray(M.reshape(-1, n, n))
    rho = spectral_radii(flat)
    bad = np.flatnonzero(np.isnan(rho))
    if bad.size:
        rho[bad] = np.abs(np.linalg.eigvals(flat[bad])).max(axis=-1)
    return rho.reshape(M.shape[:-2])
