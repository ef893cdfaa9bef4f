"""Equivalent mechanical (spring-mass) model of propellant slosh in cylindrical tanks.

Each tank of the vehicle file (``[[slosh.tanks]]``) becomes, per slosh mode ``n``, a
sloshing mass ``m_n`` on a lateral spring at station ``s_n``; the rest of the liquid is a
fixed mass that stays in the vehicle's mass table. The formulas are the linear
potential-flow results for an upright circular cylinder with a flat bottom (Abramson,
ed., *The Dynamic Behavior of Liquids in Moving Containers*, NASA SP-106, 1966, Ch. 6;
Dodge, *The New "Dynamic Behavior of Liquids in Moving Containers"*, SwRI, 2000, Ch. 3),
with ``xi_n`` the zeros of ``J1'``. SI throughout; stations are measured from the nose,
so the tank bottom is the aft end and the free surface lies ``h`` forward of it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Zeros of the derivative of the Bessel function J1 (xi_1, xi_2, xi_3): the lateral
#: slosh modes of a circular cylinder (Abramson SP-106, Table 6.1).
BESSEL_J1P_ZEROS: tuple[float, ...] = (1.8412, 5.3314, 8.5363)
#: Most slosh modes per tank the model offers.
MAX_SLOSH_MODES = len(BESSEL_J1P_ZEROS)


def fill_height(liquid_mass_kg: float | np.ndarray, radius_m: float,
                density_kg_m3: float) -> float | np.ndarray:
    """Liquid height ``h = m / (rho pi R^2)`` [m] in a flat-bottomed cylinder.

    Parameters
    ----------
    liquid_mass_kg : float or ndarray
        Liquid mass [kg].
    radius_m : float
        Tank radius R [m].
    density_kg_m3 : float
        Liquid density rho [kg/m^3].
    """
    return np.asarray(liquid_mass_kg, float) / (density_kg_m3 * np.pi * radius_m**2)


def slosh_kappa(fill_height_m: float | np.ndarray, radius_m: float,
                mode: int = 1) -> float | np.ndarray:
    """``kappa_n = (xi_n / R) tanh(xi_n h / R)`` [1/m]: the slosh frequency squared per unit
    axial acceleration, Abramson SP-106 Ch. 6, Dodge (2000) Ch. 3
    (``omega_n^2 = a kappa_n``).

    Parameters
    ----------
    fill_height_m : float or ndarray
        Liquid height h [m].
    radius_m : float
        Tank radius R [m].
    mode : int
        Slosh mode number n (1 = first).
    """
    xi = BESSEL_J1P_ZEROS[mode - 1]
    return xi / radius_m * np.tanh(xi * np.asarray(fill_height_m, float) / radius_m)


def slosh_frequency_rad_s(axial_acceleration_mps2: float, fill_height_m: float,
                          radius_m: float, mode: int = 1) -> float:
    """Slosh natural frequency ``omega_n = sqrt((a xi_n / R) tanh(xi_n h / R))`` [rad/s]
    (Abramson SP-106 Ch. 6; Dodge 2000 Ch. 3).

    Parameters
    ----------
    axial_acceleration_mps2 : float
        Axial specific force a (thrust and drag over mass) [m/s^2]; none (<= 0) gives 0.
    fill_height_m, radius_m : float
        Liquid height h and tank radius R [m].
    mode : int
        Slosh mode number n.
    """
    a = max(float(axial_acceleration_mps2), 0.0)
    return float(np.sqrt(a * slosh_kappa(fill_height_m, radius_m, mode)))


def sloshing_mass_ratio(fill_height_m: float | np.ndarray, radius_m: float,
                        mode: int = 1) -> float | np.ndarray:
    """``m_n / m_liquid = 2 R tanh(xi_n h / R) / (xi_n (xi_n^2 - 1) h)`` [-], Abramson
    SP-106 Ch. 6 / Dodge (2000) Ch. 3 (spring-mass and pendulum models alike).

    The limit ``h -> 0`` is ``2 / (xi_n^2 - 1)`` (0.84 for the first mode).

    Parameters
    ----------
    fill_height_m : float or ndarray
        Liquid height h [m].
    radius_m : float
        Tank radius R [m].
    mode : int
        Slosh mode number n.
    """
    xi = BESSEL_J1P_ZEROS[mode - 1]
    h = np.maximum(np.asarray(fill_height_m, float), 1e-9 * radius_m)
    return 2.0 * radius_m * np.tanh(xi * h / radius_m) / (xi * (xi * xi - 1.0) * h)


def sloshing_mass_height(fill_height_m: float | np.ndarray, radius_m: float,
                         mode: int = 1) -> float | np.ndarray:
    """Height of the sloshing mass above the tank bottom ``h_n = h - (R / xi_n)
    tanh(xi_n h / (2R))`` [m] (spring-mass model).

    Dodge (2000), Ch. 3, writes it from the liquid's centre of mass,
    ``l_n = h/2 - (R / xi_n) tanh(xi_n h / 2R)``; it is the centre of the lateral wall
    pressure of mode ``n`` (``int_0^h z cosh(xi z/R) dz / int_0^h cosh(xi z/R) dz``), the
    point where the spring force must act. Deep tanks: ``R / xi_n`` below the free
    surface; shallow ones: half the depth.

    Parameters
    ----------
    fill_height_m : float or ndarray
        Liquid height h [m].
    radius_m : float
        Tank radius R [m].
    mode : int
        Slosh mode number n.
    """
    xi = BESSEL_J1P_ZEROS[mode - 1]
    h = np.asarray(fill_height_m, float)
    return h - radius_m / xi * np.tanh(xi * h / (2.0 * radius_m))


@dataclass(frozen=True)
class SloshState:
    """The equivalent mechanical model of one tank mode at one instant (SI).

    Attributes
    ----------
    name : str
        Tank name (with ``#n`` for modes above the first).
    mode : int
        Slosh mode number.
    radius_m, fill_height_m, liquid_mass_kg : float
        Tank radius, liquid height and liquid mass.
    slosh_mass_kg, fixed_mass_kg : float
        Sloshing mass m_n and the rest of the liquid (fixed to the tank).
    attachment_station_m : float
        Station of the sloshing mass from the nose [m].
    kappa_per_m : float
        ``omega_n^2 / a`` [1/m].
    frequency_hz : float
        Natural frequency in the given axial field [Hz].
    damping : float
        Damping ratio [-].
    """

    name: str
    mode: int
    radius_m: float
    fill_height_m: float
    liquid_mass_kg: float
    slosh_mass_kg: float
    fixed_mass_kg: float
    attachment_station_m: float
    kappa_per_m: float
    frequency_hz: float
    damping: float

    def to_dict(self) -> dict:
        """The ``slosh.json`` record of this tank mode."""
        return {"name": self.name, "mode": self.mode, "radius_m": self.radius_m,
                "fill_height_m": self.fill_height_m, "liquid_mass_kg": self.liquid_mass_kg,
                "slosh_mass_kg": self.slosh_mass_kg, "fixed_mass_kg": self.fixed_mass_kg,
                "attachment_station_m": self.attachment_station_m,
                "frequency_hz": self.frequency_hz, "damping": self.damping}


def tank_liquid_mass(tank, fuel_fraction: float | np.ndarray) -> np.ndarray:
    """Liquid mass of a ``[[slosh.tanks]]`` entry at a fuel fraction [kg] (linear in its
    ``fuel_fraction`` / ``liquid_mass_kg`` table, held beyond its ends).

    Parameters
    ----------
    tank : SloshTank
        Validated ``[[slosh.tanks]]`` entry.
    fuel_fraction : float or numpy.ndarray
        Fuel fraction [-] (1 full, 0 empty).
    """
    ff = np.asarray(tank.fuel_fraction, float)
    mass = np.asarray(tank.liquid_mass_kg, float)
    order = np.argsort(ff)
    return np.interp(np.asarray(fuel_fraction, float), ff[order], mass[order])


def tank_state(tank, fuel_fraction: float, axial_acceleration_mps2: float,
               mode: int = 1) -> SloshState:
    """The spring-mass model of one mode of a ``[[slosh.tanks]]`` entry (:class:`SloshState`).

    Parameters
    ----------
    tank : SloshTank
        Validated tank entry (file units are SI here).
    fuel_fraction : float
        Vehicle fuel fraction [-].
    axial_acceleration_mps2 : float
        Axial specific force [m/s^2].
    mode : int
        Slosh mode number.
    """
    m_liq = float(tank_liquid_mass(tank, fuel_fraction))
    h = float(fill_height(m_liq, tank.radius_m, tank.liquid_density_kg_m3))
    ratio = float(sloshing_mass_ratio(h, tank.radius_m, mode)) if m_liq > 0.0 else 0.0
    m_n = ratio * m_liq
    hn = float(sloshing_mass_height(h, tank.radius_m, mode))
    kappa = float(slosh_kappa(h, tank.radius_m, mode))
    name = tank.name if mode == 1 else f"{tank.name}#{mode}"
    return SloshState(name=name, mode=mode, radius_m=tank.radius_m, fill_height_m=h,
                      liquid_mass_kg=m_liq, slosh_mass_kg=m_n, fixed_mass_kg=m_liq - m_n,
                      attachment_station_m=tank.bottom_station_m - hn, kappa_per_m=kappa,
                      frequency_hz=slosh_frequency_rad_s(axial_acceleration_mps2, h,
                                                         tank.radius_m, mode) / (2 * np.pi),
                      damping=tank.damping_ratio)


def slosh_tables(tanks, n_nodes: int = 101) -> dict:
    """The core's slosh tables on a fuel-fraction grid (``VehicleParams`` slosh fields).

    One element per tank and mode (tank order, then mode); ``slosh_mass`` [kg],
    ``slosh_station`` [m from the nose], ``slosh_kappa`` [1/m] on ``slosh_fuel_nodes``
    (``n_nodes`` equally spaced fractions from 0 to 1; the core interpolates linearly,
    which the 1 % grid keeps within 0.1 % of the formulas except very near empty).

    Parameters
    ----------
    tanks : sequence of SloshTank
        Validated ``[[slosh.tanks]]`` entries.
    n_nodes : int
        Fuel-fraction nodes.
    """
    nodes = np.linspace(0.0, 1.0, n_nodes)
    masses, stations, kappas, zetas = [], [], [], []
    for tank in tanks:
        for mode in range(1, tank.modes + 1):
            states = [tank_state(tank, f, 0.0, mode) for f in nodes]
            masses.append([s.slosh_mass_kg for s in states])
            stations.append([s.attachment_station_m for s in states])
            kappas.append([s.kappa_per_m for s in states])
            zetas.append(tank.damping_ratio)
    c = np.ascontiguousarray
    if not masses:
        return {}
    return dict(n_slosh=len(masses), slosh_fuel_nodes=c(nodes),
                slosh_mass=c(np.array(masses).T), slosh_station=c(np.array(stations).T),
                slosh_kappa=c(np.array(kappas).T), slosh_zeta=c(np.array(zetas, float)))
