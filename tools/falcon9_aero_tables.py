"""Generate the aerodynamic tables of the bundled Falcon 9 vehicle file.

Provenance of every number (also written into ``falcon9.toml``):

* Zero-alpha axial-force coefficient C_A0(M), normal-force slope C_N_alpha(M) and centre of
  pressure x_cp/L_ref(M): Atlas SLV-3D tables quoted in docs/references.md ("Public figures").
  Falcon 9 and Atlas are slender cylinders with ogive noses; coefficients are used with the
  Falcon 9 reference area (geometric similarity) and the Atlas centre-of-pressure stations
  are scaled by the diameter ratio 3.66/3.05 (the nose generates the linear normal force).
* Non-linear normal force at larger angles: Allen-Perkins viscous cross-flow,
  C_N = C_N_alpha sin(a) cos(a) + eta C_dc (S_plan / S_ref) sin^2(a), with eta = 0.7 and
  C_dc = 1.2 (assumptions: Jorgensen's eta for fineness ratio ~19, subsonic cylinder
  cross-flow drag), acting at half the vehicle length.
* C_A(alpha, M) = C_A0(M) cos^2(alpha) (assumption).

Run ``python tools/falcon9_aero_tables.py`` to print the TOML arrays.
"""

from __future__ import annotations

import numpy as np

LENGTH_M = 70.0
DIAMETER_M = 3.66
ATLAS_LREF_M = 38.1
ATLAS_DIAMETER_M = 3.05
ETA = 0.7
CDC = 1.2

MACH = np.array([0.0, 0.5, 0.8, 0.9, 1.0, 1.1, 1.25, 1.5, 2.0, 2.5, 3.5, 4.0, 4.5, 6.0, 7.0, 8.0,
                 10.0])
ALPHA_DEG = np.array([0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 15.0, 20.0, 30.0, 45.0, 60.0, 90.0])

CA_M = [0, 0.5, 0.8, 0.9, 1.0, 1.1, 1.25, 1.5, 2.0, 2.5, 3.5, 4.5, 6, 8, 10]
CA_V = [0.373, 0.345, 0.391, 0.481, 0.725, 0.773, 0.740, 0.622, 0.459, 0.374, 0.303, 0.273,
        0.259, 0.267, 0.289]
CNA_M = [0.5, 0.8, 1.0, 1.15, 2.0, 4.0, 7.0, 10.0]
CNA_V = [3.19, 3.36, 4.26, 3.88, 4.19, 4.56, 4.57, 4.26]
XCP_M = [0.5, 1.0, 1.15, 2.0, 4.0, 10.0]
XCP_V = [0.149, 0.217, 0.108, 0.176, 0.223, 0.294]


def slender_body_tables(length_m: float, diameter_m: float
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """C_A, C_N and x_cp [m from nose] on (ALPHA_DEG x MACH) of a slender liquid booster of
    the given length and diameter [m]: the Atlas SLV-3D data with the reference area of the
    vehicle, the Atlas centre-of-pressure stations scaled by the diameter ratio, and the
    viscous cross-flow at half the length (the method of this module's docstring)."""
    ref_area = np.pi * (diameter_m / 2) ** 2
    a = np.deg2rad(ALPHA_DEG)[:, None]
    ca0 = np.interp(MACH, CA_M, CA_V)[None, :]
    cna = np.interp(MACH, CNA_M, CNA_V)[None, :]
    x_lin = (np.interp(MACH, XCP_M, XCP_V) * ATLAS_LREF_M * diameter_m / ATLAS_DIAMETER_M
             )[None, :]
    cn_lin = cna * np.sin(a) * np.cos(a)
    cn_cf = ETA * CDC * (length_m * diameter_m / ref_area) * np.sin(a) ** 2
    cn = cn_lin + cn_cf
    with np.errstate(invalid="ignore", divide="ignore"):
        xcp = np.where(cn > 0, (cn_lin * x_lin + cn_cf * 0.5 * length_m) / cn, x_lin)
    ca = ca0 * np.cos(a) ** 2
    return ca, cn + 0 * ca, xcp + 0 * ca


def tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return C_A, C_N and x_cp [m from nose] of Falcon 9 on (ALPHA_DEG x MACH)."""
    return slender_body_tables(LENGTH_M, DIAMETER_M)


def _rows(name: str, table: np.ndarray, fmt: str) -> str:
    lines = [f"{name} = ["]
    for i, row in enumerate(table):
        vals = ", ".join(format(v, fmt) for v in row)
        lines.append(f"  [{vals}],  # alpha {ALPHA_DEG[i]:g} deg")
    lines.append("]")
    return "\n".join(lines)


def toml_arrays(ca: np.ndarray, cn: np.ndarray, xcp: np.ndarray) -> str:
    """The ``[aerodynamics]`` arrays of a vehicle file."""
    return "\n".join(["mach = [" + ", ".join(f"{m:g}" for m in MACH) + "]",
                      "alpha_deg = [" + ", ".join(f"{a:g}" for a in ALPHA_DEG) + "]",
                      _rows("axial_force_coefficient", ca, ".4f"),
                      _rows("normal_force_coefficient", cn, ".4f"),
                      _rows("center_of_pressure_from_nose_m", xcp, ".3f")])


if __name__ == "__main__":
    print(toml_arrays(*tables()))
