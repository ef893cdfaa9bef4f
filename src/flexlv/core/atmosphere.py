"""U.S. Standard Atmosphere 1976 (compiled), valid from -5 km to any altitude.

* 0-86 km (geometric): the seven geopotential layers of the standard, with its constants
  (r0 = 6 356 766 m, g0 = 9.80665 m/s^2, R* = 8.31432 J/(mol K), M0 = 28.9644 kg/kmol).
  The molecular-weight correction above 80 km (at most 0.04 % in temperature) is neglected.
* 86-1000 km: the standard's published table of kinetic temperature, pressure and density
  (U.S. Standard Atmosphere 1976, NOAA-S/T 76-1562, Table I), interpolated linearly in
  temperature and in log pressure / log density.
* Above 1000 km: pressure and density continue exponentially with the scale height of the
  last table interval and the temperature is held; the model never fails.

The speed of sound is ``sqrt(gamma R T)`` with ``gamma = 1.4`` everywhere; above 86 km the
standard does not define it and this continuation is a convention (it only matters for the
Mach number of a vehicle that has left the sensible atmosphere).
"""

from __future__ import annotations

import numpy as np
from numba import njit

EARTH_RADIUS_M = 6356766.0  # r0 of the 1976 standard
G0 = 9.80665  # m/s^2, standard gravity
GAS_CONSTANT_AIR = 8314.32 / 28.9644  # J/(kg K), R*/M0 of the 1976 standard
GAMMA_AIR = 1.4

# Geopotential layer bases [m'], base temperatures [K] and lapse rates [K/m'] (1976, Table 4).
_H_BASE = np.array([0.0, 11000.0, 20000.0, 32000.0, 47000.0, 51000.0, 71000.0, 84852.0])
_LAPSE = np.array([-0.0065, 0.0, 0.001, 0.0028, 0.0, -0.0028, -0.002, 0.0])
_T_BASE = np.empty(8)
_P_BASE = np.empty(8)
_T_BASE[0] = 288.15
_P_BASE[0] = 101325.0
for _k in range(7):
    _dh = _H_BASE[_k + 1] - _H_BASE[_k]
    _T_BASE[_k + 1] = _T_BASE[_k] + _LAPSE[_k] * _dh
    if _LAPSE[_k] == 0.0:
        _P_BASE[_k + 1] = _P_BASE[_k] * np.exp(-G0 * _dh / (GAS_CONSTANT_AIR * _T_BASE[_k]))
    else:
        _P_BASE[_k + 1] = _P_BASE[_k] * (_T_BASE[_k + 1] / _T_BASE[_k]) ** (
            -G0 / (GAS_CONSTANT_AIR * _LAPSE[_k])
        )

# Upper atmosphere, geometric altitude [m]: kinetic T [K], p [Pa], rho [kg/m^3]
# (U.S. Standard Atmosphere 1976, Table I).
_Z_UP = np.array(
    [86e3, 90e3, 95e3, 100e3, 110e3, 120e3, 130e3, 150e3, 200e3, 250e3, 300e3, 400e3, 500e3,
     600e3, 800e3, 1000e3]
)
_T_UP = np.array(
    [186.87, 186.87, 188.42, 195.08, 240.00, 360.00, 469.27, 634.39, 854.56, 941.33, 976.01,
     995.83, 999.24, 999.85, 999.99, 1000.0]
)
_LOGP_UP = np.log(
    np.array(
        [3.7338e-1, 1.8359e-1, 7.5966e-2, 3.2011e-2, 7.1042e-3, 2.5382e-3, 1.2505e-3, 4.5422e-4,
         8.4736e-5, 2.4767e-5, 8.7704e-6, 1.4518e-6, 3.0236e-7, 8.2130e-8, 1.7036e-8, 7.5138e-9]
    )
)
_LOGRHO_UP = np.log(
    np.array(
        [6.958e-6, 3.416e-6, 1.393e-6, 5.604e-7, 9.708e-8, 2.222e-8, 8.152e-9, 2.076e-9,
         2.541e-10, 6.073e-11, 1.916e-11, 2.803e-12, 5.215e-13, 1.137e-13, 1.136e-14, 3.561e-15]
    )
)
_Z_MIN = -5000.0


@njit(cache=True, _nrt=False, forceinline=True)
def us1976(altitude_m: float) -> tuple[float, float, float, float]:
    """Standard atmosphere at a geometric altitude.

    Parameters
    ----------
    altitude_m : float
        Geometric altitude above mean sea level [m]. Values below -5 km are clamped.

    Returns
    -------
    temperature_K, pressure_Pa, density_kgpm3, speed_of_sound_mps : float
    """
    z = max(altitude_m, _Z_MIN)
    if z < 86000.0:
        h = EARTH_RADIUS_M * z / (EARTH_RADIUS_M + z)  # geopotential altitude [m']
        k = 0
        while k < 6 and h >= _H_BASE[k + 1]:
            k += 1
        dh = h - _H_BASE[k]
        lapse = _LAPSE[k]
        T = _T_BASE[k] + lapse * dh
        if lapse == 0.0:
            p = _P_BASE[k] * np.exp(-G0 * dh / (GAS_CONSTANT_AIR * _T_BASE[k]))
        else:
            p = _P_BASE[k] * (T / _T_BASE[k]) ** (-G0 / (GAS_CONSTANT_AIR * lapse))
        rho = p / (GAS_CONSTANT_AIR * T)
    else:
        n = _Z_UP.shape[0]
        if z >= _Z_UP[n - 1]:
            i = n - 2
        else:
            i = 0
            while _Z_UP[i + 1] <= z:
                i += 1
        w = (z - _Z_UP[i]) / (_Z_UP[i + 1] - _Z_UP[i])
        if w > 1.0:  # above 1000 km: exponential tail, temperature held
            T = _T_UP[n - 1]
        else:
            T = _T_UP[i] + w * (_T_UP[i + 1] - _T_UP[i])
        p = np.exp(_LOGP_UP[i] + w * (_LOGP_UP[i + 1] - _LOGP_UP[i]))
        rho = np.exp(_LOGRHO_UP[i] + w * (_LOGRHO_UP[i + 1] - _LOGRHO_UP[i]))
    a = np.sqrt(GAMMA_AIR * GAS_CONSTANT_AIR * T)
    return T, p, rho, a


def atmosphere_table(altitudes_m: np.ndarray) -> np.ndarray:
    """Vectorised :func:`us1976`: rows of (T [K], p [Pa], rho [kg/m^3], a [m/s]).

    Parameters
    ----------
    altitudes_m : numpy.ndarray
        Geometric altitudes [m].
    """
    z = np.atleast_1d(np.asarray(altitudes_m, dtype=float))
    return np.array([us1976(float(zi)) for zi in z])
