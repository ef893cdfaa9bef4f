"""Slosh and tail-wags-dog figures of a vehicle along its nominal flight (``flexlv slosh``).

The equivalent mechanical model of each ``[[slosh.tanks]]`` entry
(:mod:`flexlv.model.slosh`) evaluated at the fill level and the axial specific force of
the nominal trajectory, and the tail-wags-dog zero of the gimballed engines. No file I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from flexlv.core.atmosphere import us1976
from flexlv.core.dynamics import (
    derivatives,
    vehicle_fuel,
    vehicle_mass_properties,
    vehicle_thrust,
)
from flexlv.core.params import IX_OMEGA, IX_POS, IX_QUAT, IX_VEL, VehicleParams
from flexlv.core.rotations import quat_to_dcm
from flexlv.flight.simulate import SimulationOptions, simulate
from flexlv.model.prepared import as_vehicle
from flexlv.model.slosh import tank_state
from flexlv.validation import checked_arguments

if TYPE_CHECKING:
    from pathlib import Path

    from flexlv.model.prepared import Vehicle
    from flexlv.model.vehicle import VehicleFile


def axial_specific_force(p: VehicleParams, t: float, x: np.ndarray, u: np.ndarray) -> float:
    """Axial specific force ``(F_aero + F_T) . e1 / m`` [m/s^2] at ``(t, x, u)``: the field
    that restores a tank's free surface (thrust less drag, over mass; gravity acts on the
    liquid and the tank alike and does not enter).

    It is read from Eq. RigidDyn itself: ``u' + (q w - r v) - g (R_I^B e3)_x`` of the
    plant without slosh (``p``'s slosh elements are dropped for the evaluation).

    Parameters
    ----------
    p : VehicleParams
        Plant parameter record (SI).
    t : float
        Flight time [s].
    x : numpy.ndarray
        Plant state vector (SI: m, m/s, rad, rad/s).
    u : numpy.ndarray
        Engine gimbal angles [rad].
    """
    p0 = p._replace(n_slosh=0) if p.n_slosh else p
    n_x = x.shape[0] - 4 * p.n_slosh
    xd = derivatives(t, x[:n_x], u, p0)
    C = quat_to_dcm(x[IX_QUAT:IX_QUAT + 4])
    pr, qr, rr = x[IX_OMEGA:IX_OMEGA + 3]
    del pr
    return float(xd[IX_VEL] + (qr * x[IX_VEL + 2] - rr * x[IX_VEL + 1]) - p.gravity * C[2, 0])


def tail_wags_dog_zero(p: VehicleParams, t: float, x: np.ndarray) -> dict:
    """The tail-wags-dog zero ``omega_twd^2 = T l_c / (m_R l_R l_c + I_R)`` [rad/s]
    (Greensite 1970, Ch. 5) of one engine at ``(t, x)``: every gimballed engine has the
    same ratio, so the cluster's zero is the engine's. ``thrust_n`` is per engine.

    Parameters
    ----------
    p : VehicleParams
        Plant parameter record (SI).
    t : float
        Flight time [s].
    x : numpy.ndarray
        Plant state vector (SI: m, m/s, rad, rad/s).

    Returns
    -------
    dict
        ``zero_rad_s`` (None without engine inertia), ``thrust_n``, ``gimbal_to_cg_m``,
        ``engine_mass_kg``, ``engine_cg_offset_m``, ``engine_inertia_kgm2``, ``per``.
    """
    _, pressure, _, _ = us1976(-float(x[IX_POS + 2]))
    T = vehicle_thrust(pressure, t, vehicle_fuel(t, p)[2], p)
    _, xcg, _, _ = vehicle_mass_properties(t, p)
    l_c = p.gimbal_station - xcg
    den = p.engine_moving_mass * p.engine_cg_offset * l_c + p.engine_inertia
    zero = float(np.sqrt(T * l_c / den)) if den > 0.0 and T > 0.0 else None
    return {"zero_rad_s": zero, "thrust_n": float(T), "gimbal_to_cg_m": float(l_c),
            "engine_mass_kg": float(p.engine_moving_mass),
            "engine_cg_offset_m": float(p.engine_cg_offset),
            "engine_inertia_kgm2": float(p.engine_inertia), "per": "engine",
            "engines": int(p.engine_lambda.shape[0])}


@dataclass(frozen=True)
class SloshAnalysis:
    """The slosh model of a vehicle's tanks at one time and along the nominal flight.

    Attributes
    ----------
    vehicle : str
        Vehicle name.
    t_s : float
        Time of the snapshot [s].
    axial_acceleration_mps2 : float
        Axial specific force at that time [m/s^2].
    tanks : tuple of SloshState
        Each tank mode at that time (:class:`flexlv.model.slosh.SloshState`).
    coupled : bool
        Whether the vehicle file couples the slosh into its flight (``[slosh] enabled``).
    times, axial_acceleration : ndarray
        Along the flight [s], [m/s^2].
    frequency_hz, slosh_mass_kg : ndarray (n_t, n_tank_modes)
        Along the flight.
    names : tuple of str
        Tank-mode names (columns).
    """

    vehicle: str
    t_s: float
    axial_acceleration_mps2: float
    tanks: tuple
    coupled: bool
    times: np.ndarray = field(repr=False)
    axial_acceleration: np.ndarray = field(repr=False)
    frequency_hz: np.ndarray = field(repr=False)
    slosh_mass_kg: np.ndarray = field(repr=False)
    names: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        """``slosh.json`` content."""
        return {"vehicle": self.vehicle, "t_s": self.t_s,
                "axial_acceleration_mps2": self.axial_acceleration_mps2,
                "coupled": self.coupled,
                "tanks": [s.to_dict() for s in self.tanks],
                "along_flight": {"t_s": self.times.tolist(),
                                 "axial_acceleration_mps2": self.axial_acceleration.tolist(),
                                 "tanks": [{"name": n,
                                            "frequency_hz": self.frequency_hz[:, k].tolist(),
                                            "slosh_mass_kg": self.slosh_mass_kg[:, k].tolist()}
                                           for k, n in enumerate(self.names)]}}


def slosh_states_at(vf, fuel: float, axial: float) -> list:
    """Every tank mode of a vehicle file at a fuel fraction and axial field.

    Parameters
    ----------
    vf : VehicleFile
        Validated vehicle file.
    fuel : float
        Fuel fraction [-] (1 full, 0 empty).
    axial : float
        Axial specific force [m/s^2].
    """
    if vf.slosh is None:
        return []
    return [tank_state(tank, fuel, axial, mode) for tank in vf.slosh.tanks
            for mode in range(1, tank.modes + 1)]


@checked_arguments
def slosh_analysis(vehicle: Vehicle | VehicleFile | str | Path, t_s: float | None = None,
                   dt_s: float = 1.0) -> SloshAnalysis:
    """The slosh model of a vehicle's tanks along its nominal (rigid) flight.

    Parameters
    ----------
    vehicle : Vehicle, VehicleFile, str or Path
        The vehicle (prepared once if a name or path); it must declare ``[[slosh.tanks]]``.
    t_s : float, optional
        Time of the snapshot [s]; default the time of maximum dynamic pressure.
    dt_s : float
        Spacing of the along-flight samples [s].

    Raises
    ------
    ValueError
        For a vehicle without tanks or a time outside the flight.
    """
    v = as_vehicle(vehicle)
    vf = v.file
    if vf.slosh is None or not vf.slosh.tanks:
        raise ValueError(f"{v.name} declares no [[slosh.tanks]]")
    nominal = simulate(v, SimulationOptions(rigid=True, bending_filter=v.trim_filter))
    p = v.plant(rigid=True)
    if t_s is None:
        t_s = float(nominal.times[int(np.argmax(nominal.channel("qbar_pa")))])
    if not (0.0 <= t_s <= nominal.t_end + 1e-9):
        raise ValueError(f"time {t_s:g} s is outside the flight (0 .. {nominal.t_end:g} s)")
    dt = float(nominal.times[1] - nominal.times[0])

    def at(t: float) -> tuple[float, float]:
        k = min(int(round(t / dt)), nominal.times.shape[0] - 1)
        a = axial_specific_force(p, float(nominal.times[k]), nominal.states[k],
                                 nominal.commands[k])
        f, _, _ = vehicle_fuel(float(nominal.times[k]), p)
        return a, f

    a0, f0 = at(t_s)
    states = tuple(slosh_states_at(vf, f0, a0))
    times = np.arange(0.0, nominal.t_end + 1e-9, dt_s)
    acc, freq, mass = [], [], []
    for t in times:
        a, f = at(float(t))
        s = slosh_states_at(vf, f, a)
        acc.append(a)
        freq.append([x.frequency_hz for x in s])
        mass.append([x.slosh_mass_kg for x in s])
    return SloshAnalysis(vehicle=v.name, t_s=float(t_s), axial_acceleration_mps2=a0,
                         tanks=states, coupled=bool(vf.slosh.enabled), times=times,
                         axial_acceleration=np.asarray(acc), frequency_hz=np.asarray(freq),
                         slosh_mass_kg=np.asarray(mass), names=tuple(s.name for s in states))
