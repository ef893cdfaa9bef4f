"""Probes of the flight computer's loop for time-domain margins: a factor on the attitude
law's command and an added transport delay on it (issue 31, item 2).

NASA's SLS flight-control practice measures *time-domain margins* on the nonlinear
simulation (Kiefer et al., "Time-Domain Margin Testing of the SLS Flight Control
System", NTRS 20160001833): the loop gain, up and down, and an added delay are raised
until the flight stops being ok, and compared with the frequency-domain margins of the
frozen-time models. Both probes act where the frequency-domain margins break the loop,
at the command (docs/theory.md, "Margin conventions"):

* **Gain.** ``v = g F(z) [k_att (e + k_int I) - k_rate omega_m]``: the law is linear in
  ``k_att`` and ``k_rate`` (``k_int`` is a ratio), so ``g`` scales both gain tables;
  within a time window the tables get nodes 1 ms inside its edges, so the factor ramps
  on and off over 1 ms.
* **Delay.** ``v_k = (1 - f) u_(k-N) + f u_(k-N-1)`` for a delay ``d = (N + f) T``:
  ``N`` whole periods and linear interpolation of the fraction ``f``, written as more
  second-order sections after the bending filter (``z^-2`` sections and one last section
  with the remainder), ahead of the command limit. The limit and the allocation are
  memoryless, so a delay ahead of them is the delay of the actuator command. Linear
  interpolation adds a gain below 1 at high frequency (``|1 - f + f e^(-j w T)|``, at
  most 1 - 2 f (1 - f) (1 - cos w T)); at the rigid crossover (w T ~ 0.02) it is within
  1e-4 of 1, so the phase is the delay's.
"""

from __future__ import annotations

import numpy as np

from flexlv.core.params import FlightComputerParams

__all__ = ["AXES", "delay_sections", "delayed_commands", "scaled_loop_gain"]

#: The flight computer's channels, in its order.
AXES = ("roll", "pitch", "yaw")
#: Half-width of the ramp at the edges of a gain window [s].
WINDOW_RAMP_S = 1e-3


def _channels(axes: tuple[str, ...]) -> list[int]:
    bad = [a for a in axes if a not in AXES]
    if bad or not axes:
        raise ValueError(f"axes must be among {', '.join(AXES)}, got {axes!r}")
    return [AXES.index(a) for a in axes]


def scaled_loop_gain(fcp: FlightComputerParams, factor: float, axes: tuple[str, ...] =
                     AXES, window_s: tuple[float, float] | None = None
                     ) -> FlightComputerParams:
    """The flight computer with its attitude law's command multiplied by ``factor`` on
    ``axes`` (throughout, or inside ``window_s``).

    Parameters
    ----------
    fcp : FlightComputerParams
        The flight computer.
    factor : float
        Loop gain factor ``g`` [-] (> 0; 2 = +6.02 dB).
    axes : tuple of str
        Channels probed: "roll", "pitch", "yaw".
    window_s : (float, float), optional
        ``(t0, t1)`` [s]: the factor applies for ``t0 <= t <= t1`` only (1-ms ramps).
    """
    cols = _channels(tuple(axes))
    times = np.asarray(fcp.gain_times, float)
    k_att, k_rate = np.array(fcp.k_att, float), np.array(fcp.k_rate, float)
    k_int = np.array(fcp.k_int, float)
    if window_s is not None:
        t0, t1 = (float(x) for x in window_s)
        if not t1 > t0:
            raise ValueError(f"window_s must be (t0, t1) with t1 > t0, got {window_s!r}")
        edges = np.array([t0 - WINDOW_RAMP_S, t0, t1, t1 + WINDOW_RAMP_S])
        new_times = np.union1d(times, edges)
        k_att, k_int, k_rate = (_resample(times, k, new_times) for k in (k_att, k_int, k_rate))
        inside = (new_times >= t0) & (new_times <= t1)
        times = new_times
    else:
        inside = np.ones(times.shape, bool)
    for c in cols:
        k_att[inside, c] *= factor
        k_rate[inside, c] *= factor
    return fcp._replace(gain_times=np.ascontiguousarray(times), k_att=np.ascontiguousarray(k_att),
                        k_int=np.ascontiguousarray(k_int), k_rate=np.ascontiguousarray(k_rate))


def _resample(times: np.ndarray, table: np.ndarray, new_times: np.ndarray) -> np.ndarray:
    """The gain table on ``new_times`` as the flight computer reads it (linear, held)."""
    if times.shape[0] == 1:
        return np.repeat(table[:1], new_times.shape[0], axis=0)
    return np.stack([np.interp(new_times, times, table[:, c]) for c in range(table.shape[1])],
                    axis=1)


def delay_sections(delay_s: float, dt: float) -> np.ndarray:
    """Second-order sections ``(n, 6)`` of a delay: ``N`` whole periods and linear
    interpolation of the fraction (module docstring); ``(0, 6)`` for no delay.

    Parameters
    ----------
    delay_s : float
        The delay [s] (>= 0).
    dt : float
        The flight computer's period [s].
    """
    if delay_s < 0.0:
        raise ValueError(f"delay must be >= 0 s, got {delay_s!r}")
    samples = delay_s / dt
    whole = int(np.floor(samples + 1e-9))
    frac = max(samples - whole, 0.0)
    if whole == 0 and frac < 1e-9:
        return np.zeros((0, 6))
    # taps of z^-whole ((1 - frac) + frac z^-1), as sections of z^-2 and one remainder
    sections = [[0.0, 0.0, 1.0, 1.0, 0.0, 0.0]] * (whole // 2)
    if whole % 2:
        sections.append([0.0, 1.0 - frac, frac, 1.0, 0.0, 0.0])
    else:
        sections.append([1.0 - frac, frac, 0.0, 1.0, 0.0, 0.0])
    return np.array(sections, float)


def delayed_commands(fcp: FlightComputerParams, delay_s: float,
                     axes: tuple[str, ...] = AXES) -> FlightComputerParams:
    """The flight computer with its commands on ``axes`` delayed: the delay's sections
    appended to those channels' filters (the others get identity sections, so that every
    channel has as many).

    Parameters
    ----------
    fcp : FlightComputerParams
        The flight computer.
    delay_s : float
        Added transport delay [s] (>= 0).
    axes : tuple of str
        Channels delayed: "roll", "pitch", "yaw".
    """
    cols = _channels(tuple(axes))
    extra = delay_sections(float(delay_s), float(fcp.dt))
    if extra.shape[0] == 0:
        return fcp
    identity = np.tile([1.0, 0.0, 0.0, 1.0, 0.0, 0.0], (extra.shape[0], 1))
    sos = np.asarray(fcp.filter_sos, float)
    rows = [np.vstack([sos[c], extra if c in cols else identity]) for c in range(3)]
    return fcp._replace(filter_sos=np.ascontiguousarray(np.stack(rows)))
