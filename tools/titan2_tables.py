"""Derived numbers of the bundled Titan II GLV vehicle file (``titan2.toml``).

The Titan II GLV (Gemini launch vehicle, Martin Co. for NASA/USAF, 12 flights 1964-66) is
flown from lift-off to first-stage burnout, with the second stage and the Gemini spacecraft
as the upper mass. This script derives, from the public figures below, every number of the
file that is not a figure itself, and prints them as TOML.

Public figures (sources; [W] = Wikipedia "Titan II GLV" infobox, which cites Gatland,
*Manned Spacecraft*, 2nd rev. ed., 1976, p. 37; [W-LR87] = Wikipedia "Aerojet LR87"
infobox; [PK] = NASA Gemini mission press kits, launch-vehicle fact sheet):

* Height 109 ft (33.22 m) with the spacecraft, diameter 10 ft (3.05 m) [W]; launch vehicle
  90 ft = stage I 63 ft (19.20 m) + stage II 27 ft (8.23 m) [PK], so the spacecraft and its
  adapter take the top 19 ft (5.79 m).
* Lift-off mass 340,000 lb (154.2 t) [W] (taken to include the spacecraft: assumption).
* Stage I: one LR87-AJ-7, two thrust chambers, 430,000 lbf (1,912.7 kN) at sea level,
  Isp 258 s (read as the sea-level value), burn 156 s [W]. LR87 diameter 1.14 m (read as the
  nozzle exit diameter of each chamber), dry mass 839 kg, vacuum Isp about 290 s [W-LR87].
* Stage II: one LR91-AJ-7, 100,000 lbf (444.8 kN), Isp 316 s, burn 180 s [W].
* Gemini spacecraft launch mass about 3,851 kg (8,490 lb) (Wikipedia "Project Gemini"
  spacecraft infobox; the flown spacecraft were 3.2-3.9 t).

Derived (this script):

* Stage I mass flow ``T_SL / (Isp_SL g0)`` = 756 kg/s, so the 156-s burn uses 117.9 t:
  the propellant of the mass table (burnt 100 % -> 0 % over 156 s, as flexlv's fuel
  schedule does).
* Per-chamber exit area ``pi (1.14/2)^2`` = 1.021 m^2 and vacuum thrust
  ``T_SL + A_e p_0`` = 1,059.8 kN per chamber, i.e. a vacuum Isp of 285.9 s, within 1.5 % of
  the published ~290 s (a consistency check of the exit-diameter reading).
* Stage II propellant ``T / (Isp g0) * 180 s`` = 25.8 t; with an assumed 2.5 t dry mass the
  stage weighs 28.3 t. Stage I dry mass (structure, engine, residuals, interstage) is what
  is left of the lift-off mass: 154.2 - 117.9 - 28.3 - 3.85 = 4.1 t.

Assumptions of the mass layout (stations from the nose, [m]): see ``LAYOUT`` below; they
follow the stage proportions of the public cut-away drawings (stage I: oxidizer tank
forward, fuel tank aft, engine bay at the tail; stage II likewise, its engine in the
interstage). Oxidizer/fuel mass ratio 1.9 (N2O4 / Aerozine 50, typical of the LR87/LR91:
assumption); densities 1,443 and 899 kg/m^3 check that the tanks hold the propellant.
The mass table is computed from this layout with the same conventions as flexlv's beam
(``flexlv.model.structure``): at fuel fraction f the aft fraction f of each stage-I tank is
full; Jyy = Jzz about the CG is the line-mass integral plus the section rotary inertia
Jxx/2; Jxx takes the structure and engines as thin shells (m r^2), the propellant and the
fuelled second stage as solid cylinders (m r^2/2, liquid spun up with the tank: an upper
bound) and the Gemini cone as 0.3 m R^2 (solid cone).

Aerodynamics: the method of ``tools/falcon9_aero_tables.py`` (Atlas SLV-3D C_A0, C_N_alpha,
x_cp tables from docs/references.md ("Public figures") plus Allen-Perkins cross-flow with
eta = 0.7, C_dc = 1.2). Titan II has Atlas's diameter (3.05 m), so the Atlas tables are used
as they are (reference area pi 1.525^2, centre-of-pressure stations unscaled); the
cross-flow part acts at half the length. The Gemini nose is blunter than Atlas's: its
extra subsonic drag is not modelled (assumption).

Extra mass-table nodes at 10 % and 5 % fuel: near burnout the last propellant sits at the
aft end of the tanks and Jyy falls steeply (linear interpolation from 25 % to 0 % would
overstate the control moment per inertia by 30 % at 10 % fuel).

Bending stiffness (``--calibrate``): a uniform EI solved so that the first free-free
bending mode of the beam at ``modes.reference_fuel_fraction`` is ``TARGET_F1_HZ``. The
Titan II lateral bending frequencies are not in the public sources used here; the target
4.5 Hz is an assumption ("a few Hz", above the 10-rad/s passband of flexlv's elliptic
bending filter). Check: the resulting EI = 3.38e9 N m^2 is a thin aluminium shell
(E = 72 GPa, R = 1.525 m) with a 4.2-mm smeared wall, plausible for Titan's integrally
stiffened tanks.

Run ``python tools/titan2_tables.py`` to print the TOML arrays, ``--calibrate`` (after
``titan2.toml`` exists) to solve the stiffness, ``--gains`` to print the roll gains.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from falcon9_aero_tables import slender_body_tables, toml_arrays  # noqa: E402

G0 = 9.80665
P0 = 101325.0
LBF = 4.4482216152605
LB = 0.45359237
FT = 0.3048

# ---- public figures --------------------------------------------------------------------------
LENGTH_M = round(109 * FT, 2)        # [W] 109 ft
DIAMETER_M = 3.05                    # [W] 10 ft
LIFTOFF_KG = 340000 * LB             # [W]
T_SL_TOTAL_N = 430000 * LBF          # [W] stage I, two chambers
ISP_SL_S = 258.0                     # [W]
BURN_S = 156.0                       # [W]
EXIT_DIAMETER_M = 1.14               # [W-LR87] diameter
LR87_KG = 839.0                      # [W-LR87] dry mass
T2_N = 100000 * LBF                  # [W] stage II
ISP2_S = 316.0                       # [W]
BURN2_S = 180.0                      # [W]
GEMINI_KG = 3851.0                   # Wikipedia "Project Gemini" spacecraft launch mass
STAGE1_LEN_M = 63 * FT               # [PK]
STAGE2_LEN_M = 27 * FT               # [PK]

# ---- assumptions -----------------------------------------------------------------------------
STAGE2_DRY_KG = 2500.0               # assumption: stage II structure + LR91
OF_RATIO = 1.9                       # assumption: N2O4 / A-50 mass ratio
RHO_OX, RHO_FUEL = 1443.0, 899.0     # N2O4, Aerozine 50 densities [kg/m^3] (handbook)
R = DIAMETER_M / 2

# derived propellants
MDOT1 = T_SL_TOTAL_N / (ISP_SL_S * G0)
PROP1_KG = MDOT1 * BURN_S
PROP2_KG = T2_N / (ISP2_S * G0) * BURN2_S
STAGE2_KG = PROP2_KG + STAGE2_DRY_KG
STAGE1_DRY_KG = LIFTOFF_KG - PROP1_KG - STAGE2_KG - GEMINI_KG
EXIT_AREA_M2 = np.pi * (EXIT_DIAMETER_M / 2) ** 2
T_VAC_PER_CHAMBER_N = T_SL_TOTAL_N / 2 + EXIT_AREA_M2 * P0

X_S2 = round(LENGTH_M - STAGE1_LEN_M - STAGE2_LEN_M, 2)   # top of stage II: 5.79 m
X_S1 = round(LENGTH_M - STAGE1_LEN_M, 2)                  # top of stage I: 14.02 m
GIMBAL_M = 30.3   # assumption: gimbal at the chamber head, ~2.9 m above the exit (LR87 3.13 m)
ENGINE_CG_M = 31.4  # assumption: engine mass centre between gimbal and exit

OX1, FUEL1 = PROP1_KG * OF_RATIO / (1 + OF_RATIO), PROP1_KG / (1 + OF_RATIO)
OX2, FUEL2 = PROP2_KG * OF_RATIO / (1 + OF_RATIO), PROP2_KG / (1 + OF_RATIO)

# Mass layout (station m from the nose). kind: "shell" (m r^2), "solid" (m r^2 / 2),
# "cone" (0.3 m R^2) for Jxx. Dry bands of stage I share out STAGE1_DRY_KG - LR87_KG.
_S1_INTERSTAGE = (X_S1, 15.2, 350.0)             # assumption: interstage truss + skirt, kg
_S1_TANKS = (15.2, 30.2, 150.0 * 15.0)           # assumption: tank walls, 150 kg/m
_S1_AFT = (30.2, LENGTH_M, STAGE1_DRY_KG - LR87_KG - 350.0 - 2250.0)  # thrust structure...
SEGMENTS = [
    # (name, start, end, mass kg, kind)
    ("Gemini reentry module + R&R section", 0.0, 3.45, 0.5 * GEMINI_KG, "cone"),
    ("Gemini adapter (retro + equipment)", 3.45, X_S2, 0.5 * GEMINI_KG, "cone"),
    ("stage II forward skirt, guidance/control truss", X_S2, 6.6, 300.0, "shell"),
    ("stage II oxidizer (N2O4), full", 6.6, 9.0, OX2, "solid"),
    ("stage II fuel (A-50), full", 9.0, 11.0, FUEL2, "solid"),
    ("stage II tank walls", 6.6, 11.0, 660.0, "shell"),
    ("stage II engine section (LR91) and aft skirt", 11.0, X_S1, STAGE2_DRY_KG - 960.0, "shell"),
    ("stage I interstage", *_S1_INTERSTAGE, "shell"),
    ("stage I tank walls", *_S1_TANKS, "shell"),
    ("stage I engine bay, thrust structure, residuals", *_S1_AFT, "shell"),
]
TANKS = [("N2O4", 15.2, 23.2, OX1), ("A-50", 23.8, 30.2, FUEL1)]   # stage I, drained
POINT_MASSES = [("LR87-AJ-7 (two chambers)", ENGINE_CG_M, LR87_KG)]  # chambers at r = R/2
FUEL_FRACTIONS = [1.0, 0.75, 0.5, 0.25, 0.1, 0.05, 0.0]


def _jxx_per_kg(kind: str) -> float:
    return {"shell": R**2, "solid": 0.5 * R**2, "cone": 0.3 * R**2}[kind]


def mass_table(f: float, n: int = 4000) -> tuple[float, float, float, float]:
    """Mass [kg], CG [m], Jxx and Jyy [kg m^2] of the layout at fuel fraction ``f``."""
    s = np.linspace(0.0, LENGTH_M, n + 1)
    mid = 0.5 * (s[:-1] + s[1:])
    dl = np.diff(s)
    mu = np.zeros(n)
    jx = 0.0

    def band(a: float, b: float, mass: float) -> None:
        overlap = np.clip(np.minimum(s[1:], b) - np.maximum(s[:-1], a), 0.0, None)
        mu[:] += mass / (b - a) * overlap / dl

    for _, a, b, m, kind in SEGMENTS:
        band(a, b, m)
        jx += m * _jxx_per_kg(kind)
    for _, a, b, m in TANKS:
        if f > 0:
            band(b - f * (b - a), b, f * m)
            jx += f * m * _jxx_per_kg("solid")
    pm = [(x, m) for _, x, m in POINT_MASSES]
    jx += sum(m * R**2 / 4 for _, m in pm)   # chambers at r = R/2: m (R/2)^2
    mass = float(np.sum(mu * dl) + sum(m for _, m in pm))
    xcg = float((np.sum(mu * dl * mid) + sum(m * x for x, m in pm)) / mass)
    jyy = float(np.sum(mu * dl * ((mid - xcg) ** 2 + dl**2 / 12))
                + sum(m * (x - xcg) ** 2 for x, m in pm) + 0.5 * jx)
    return mass, xcg, float(jx), jyy


# ---- aerodynamics: the method of tools/falcon9_aero_tables.py (same Atlas data) ---------


def aero_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """C_A, C_N and x_cp [m from the nose] on (ALPHA_DEG x MACH); Titan II has Atlas's
    diameter, so the centre-of-pressure stations are not rescaled."""
    return slender_body_tables(LENGTH_M, DIAMETER_M)


def print_tables() -> None:
    print(f"# length {LENGTH_M} m, stage II top {X_S2} m, stage I top {X_S1} m")
    print(f"# stage I: mdot {MDOT1:.1f} kg/s, propellant {PROP1_KG:.0f} kg "
          f"(ox {OX1:.0f}, fuel {FUEL1:.0f}); dry {STAGE1_DRY_KG:.0f} kg")
    print(f"# stage II: propellant {PROP2_KG:.0f} kg, gross {STAGE2_KG:.0f} kg")
    print(f"# exit area {EXIT_AREA_M2:.4f} m^2, T_vac/chamber {T_VAC_PER_CHAMBER_N / 1e3:.2f} kN, "
          f"T_SL/chamber {T_SL_TOTAL_N / 2e3:.2f} kN, "
          f"Isp_vac {ISP_SL_S * T_VAC_PER_CHAMBER_N / (T_SL_TOTAL_N / 2):.1f} s")
    for name, a, b, m in TANKS:
        rho = RHO_OX if name == "N2O4" else RHO_FUEL
        need = m / rho / (np.pi * (R - 0.025) ** 2)
        print(f"# tank {name}: {m:.0f} kg needs {need:.2f} m of cylinder, given {b - a:.2f} m")
    rows = [mass_table(f) for f in FUEL_FRACTIONS]
    print("fuel_fraction = [" + ", ".join(f"{f:g}" for f in FUEL_FRACTIONS) + "]")
    print("mass_kg = [" + ", ".join(f"{r[0]:.1f}" for r in rows) + "]")
    print("cg_from_nose_mm = [" + ", ".join(f"{r[1] * 1000:.1f}" for r in rows) + "]")
    print("jxx_kgm2 = [" + ", ".join(f"{r[2]:.4e}" for r in rows) + "]")
    print("jyy_kgm2 = [" + ", ".join(f"{r[3]:.4e}" for r in rows) + "]")
    print("# structure layout (line densities)")
    for name, a, b, m, _ in SEGMENTS:
        print(f"# {name}: {a:.2f}..{b:.2f} m, {m:.1f} kg -> {m / (b - a):.1f} kg/m")
    print(toml_arrays(*aero_tables()))


# ---- stiffness calibration -------------------------------------------------------------------
TARGET_F1_HZ = 4.5   # assumption (see the docstring)


def calibrate() -> None:
    """Uniform EI giving TARGET_F1_HZ for the first bending mode of titan2.toml's beam."""
    import copy
    import tomllib

    from scipy.optimize import brentq

    from flexlv.model.structure import beam_modes
    from flexlv.model.vehicle import parse_vehicle, resolve_vehicle_path

    data = tomllib.loads(resolve_vehicle_path("titan2").read_text())

    def freqs(ei: float) -> np.ndarray:
        d = copy.deepcopy(data)
        d["structure"]["stiffness_station_m"] = [0.0, d["geometry"]["length_m"]]
        d["structure"]["bending_stiffness_Nm2"] = [ei, ei]
        vf = parse_vehicle(d, "titan2 (calibration)")
        modes, md = beam_modes(vf, vf.modes.reference_fuel_fraction, n_elastic=2)
        return modes.frequency_hz[2:4], md.correction_range

    lei = brentq(lambda z: freqs(np.exp(z))[0][0] - TARGET_F1_HZ, np.log(1e8), np.log(1e12),
                 xtol=1e-12)
    ei = float(np.exp(lei))
    f, rng = freqs(ei)
    print(f"bending_stiffness_Nm2 = [{ei:.6e}, {ei:.6e}]")
    print(f"frequencies {f[0]:.4f} Hz, {f[1]:.4f} Hz; mass correction range "
          f"{rng[0]:.3f}..{rng[1]:.3f}")


def roll_gains(wn: float = 3.0, zeta: float = 0.7) -> None:
    """Roll gains for wn, zeta at lift-off: L_dA = T_SL sum(r) / Jxx (docs/decisions.md #4)."""
    jxx = mass_table(1.0)[2]
    l_da = T_SL_TOTAL_N / 2 * 2 * (R / 2) / jxx
    k_att = wn**2 / l_da
    k_rate = 2 * zeta * wn / l_da
    print(f"L_dA = {l_da:.3f} 1/s^2; attitude {np.rad2deg(k_att):.2f} deg/rad, "
          f"rate {np.rad2deg(k_rate):.2f} deg/(rad/s)")


if __name__ == "__main__":
    if "--calibrate" in sys.argv:
        calibrate()
    elif "--gains" in sys.argv:
        roll_gains()
    else:
        print_tables()
