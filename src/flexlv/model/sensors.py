"""IMU error streams, pre-generated per flight-computer sample (issue 15).

The gyro error of sample ``k`` (body axes, rad/s) is the sum of

* angle random walk: white rate noise of standard deviation ``N / sqrt(dt)`` with ``N``
  the angle random walk coefficient [rad/sqrt(s)] (IEEE Std 952-1997, Annex C: the rate
  PSD is ``N^2``, the Allan deviation ``N / sqrt(tau)``);
* bias instability, modelled as a first-order Gauss-Markov process of standard deviation
  ``sigma_b`` and correlation time ``T_c`` (exact discretisation
  ``b_(k+1) = e^(-dt/T_c) b_k + sigma_b sqrt(1 - e^(-2 dt/T_c)) w_k``, started stationary);
* a turn-on bias, constant over the flight, drawn once per axis from ``N(0, b_0^2)``;

then the core applies the gyro bandwidth (a first-order lag of pole ``e^(-2 pi f_c dt)``)
and the quantisation (:func:`flexlv.core.engine.sensor_errors`). The attitude sensor adds a
white small-angle error of standard deviation ``sigma_att`` per axis. Every stream comes
from :func:`flexlv.model.streams.stream_rng` (seed, member, ``STREAM_SENSORS``).
"""

from __future__ import annotations

import numpy as np

from flexlv.model.streams import STREAM_SENSORS, stream_rng
from flexlv.units import DEG

#: deg/sqrt(h) -> rad/sqrt(s)
DEG_RT_H = DEG / 60.0
#: deg/h -> rad/s
DEG_H = DEG / 3600.0


def arw_noise(n: int, dt: float, arw: float, rng: np.random.Generator) -> np.ndarray:
    """White rate noise (n, 3) [rad/s] of angle random walk ``arw`` [rad/sqrt(s)] sampled
    at ``dt`` [s]: standard deviation ``arw / sqrt(dt)`` (IEEE Std 952-1997, Annex C).

    Parameters
    ----------
    n : int
        Number of samples.
    dt : float
        Sample period [s].
    arw : float
        Angle random walk coefficient N [rad/sqrt(s)].
    rng : numpy.random.Generator
        Random stream.
    """
    return rng.standard_normal((n, 3)) * (arw / np.sqrt(dt))


def gauss_markov(n: int, dt: float, sigma: float, tau_c: float,
                 rng: np.random.Generator) -> np.ndarray:
    """First-order Gauss-Markov bias (n, 3), stationary standard deviation ``sigma``,
    correlation time ``tau_c`` [s], exact discretisation at ``dt`` [s] (units of ``sigma``).

    Parameters
    ----------
    n : int
        Number of samples.
    dt : float
        Sample period [s].
    sigma : float
        Stationary standard deviation (units of the output).
    tau_c : float
        Correlation time [s].
    rng : numpy.random.Generator
        Random stream.
    """
    a = np.exp(-dt / tau_c)
    w = rng.standard_normal((n, 3)) * (sigma * np.sqrt(1.0 - a * a))
    w[0] = rng.standard_normal(3) * sigma if n else w[0]
    from scipy.signal import lfilter

    return lfilter([1.0], [1.0, -a], w, axis=0)


def sensor_noise(sensors, n: int, dt: float, rng: np.random.Generator,
                 scale: float = 1.0) -> dict:
    """The :class:`~flexlv.core.params.VehicleParams` sensor fields of a flight of ``n``
    flight-computer samples at ``dt`` [s], from a vehicle's ``[sensors]`` section.

    Parameters
    ----------
    sensors : flexlv.model.schema.Sensors
        The vehicle file's sensor section.
    n : int
        Number of flight-computer samples.
    dt : float
        Flight-computer period [s].
    rng : numpy.random.Generator
        The sensor stream (:func:`sensor_stream`).
    scale : float, optional
        Factor on every noise level (a campaign's ``sensor_noise`` dispersion; default 1).
    """
    s = sensors
    arw = s.gyro_angle_random_walk_deg_rt_h * DEG_RT_H * scale
    bi = s.gyro_bias_instability_deg_h * DEG_H * scale
    b0 = s.gyro_turn_on_bias_deg_h * DEG_H * scale
    # always drawn in the same order, whatever is zero: stable streams
    rate = arw_noise(n, dt, arw, rng)
    rate += gauss_markov(n, dt, bi, s.gyro_bias_correlation_time_s, rng)
    rate += rng.standard_normal(3)[None, :] * b0
    att = rng.standard_normal((n, 3)) * (s.attitude_noise_deg * DEG * scale)
    out = dict(gyro_quantum=s.gyro_quantization_deg_s * DEG,
               sensor_pole=(float(np.exp(-2.0 * np.pi * s.gyro_bandwidth_hz * dt))
                            if s.gyro_bandwidth_hz > 0.0 else 0.0))
    out["sensor_noise"] = np.ascontiguousarray(np.hstack([rate, att]))
    out["sensor_errors_on"] = int(bool(np.any(out["sensor_noise"] != 0.0)
                                       or out["gyro_quantum"] > 0.0 or out["sensor_pole"] > 0.0))
    return out


def sensor_stream(seed: int, member: int = 0) -> np.random.Generator:
    """The sensor-noise stream of a run (``STREAM_SENSORS`` of (seed, member)).

    Parameters
    ----------
    seed : int
        Seed of the run or campaign.
    member : int, optional
        Campaign member index (default 0).
    """
    return stream_rng(seed, member, STREAM_SENSORS)


def allan_deviation(rate: np.ndarray, dt: float, taus: np.ndarray) -> np.ndarray:
    """Overlapping Allan deviation of a rate record at the averaging times ``taus`` [s]
    (IEEE Std 952-1997, Annex C; units of ``rate``).

    Parameters
    ----------
    rate : ndarray (n,)
        Rate samples at period ``dt``.
    dt : float
        Sample period [s].
    taus : ndarray
        Averaging times [s] (multiples of ``dt``).
    """
    theta = np.concatenate([[0.0], np.cumsum(rate) * dt])
    out = []
    for tau in np.asarray(taus, float):
        m = int(round(tau / dt))
        d = theta[2 * m:] - 2.0 * theta[m:-m] + theta[:-2 * m]
        out.append(np.sqrt(np.mean(d * d) / (2.0 * (m * dt) ** 2)))
    return np.asarray(out)
