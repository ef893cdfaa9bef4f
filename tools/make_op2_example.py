"""Write tests/data/free_free_beam.op2 and .bdf: the NASTRAN example of the OP2 reader.

Run: ``python tools/make_op2_example.py`` (needs pyNastran, ``pip install 'flexlv[fe]'``).

No NASTRAN solver is available to flexlv's tests, so the eigenvectors are not computed by
NASTRAN: they are the analytic modes of a uniform Euler-Bernoulli free-free beam
(Blevins, *Formulas for Natural Frequency and Mode Shape*, 1979, Table 8-1, "free-free"),
mass-normalised and written by pyNastran's OP2 writer as a SOL 103 eigenvector table
(``OUGV1``, table code 7, single precision) with the grid geometry (``GEOM1``) of the
beam's BDF model (also written, the deck a NASTRAN user would run: ``GRID``, ``CBAR``,
``PBAR``, ``MAT1``, ``EIGRL``). docs/decisions.md, "NASTRAN modes", gives the reasons.

The beam lies along the basic x axis from the nose (x = 0) to the nozzle (x = 70 m), one
grid point per metre, so the test vehicle (Falcon 9's geometry: nozzle 70 m, sensor 15 m)
samples it at grid points. The file holds, in order of frequency:

- the six rigid-body modes (eigenvalue 0: three translations, three rotations about the
  centre);
- bending modes 1-3 in both lateral planes, each pair rotated by 30 degrees about the
  axis (an eigensolver returns a degenerate pair in an arbitrary orientation; the reader
  must turn it back into the y and z planes);
- the first axial mode and the first torsion mode between them (no lateral content, which
  the reader must skip).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

L = 70.0  # beam length [m] (Falcon 9's length, geometry.length_m)
MASS = 350_000.0  # beam mass [kg] (assumption: Falcon 9 near mid-burn)
MU = MASS / L  # mass per length [kg/m]
F1_HZ = 4.293  # first bending frequency [Hz] (chosen: Falcon 9's first mode)
BETA_L = (4.730040744862704, 7.853204624095838, 10.995607838001671)  # Blevins Table 8-1
EI = (2.0 * math.pi * F1_HZ) ** 2 * MU * L**4 / BETA_L[0] ** 4  # [N m^2]
E = 70e9  # [Pa] aluminium (the MAT1 card only; the modes use EI)
RHO = 2700.0  # [kg/m^3]
AREA = MU / RHO  # [m^2]
INERTIA = EI / E  # [m^4]
POLAR = 2.0 * INERTIA  # [m^4] thin-walled circular tube: J = 2 I
AXIAL_HZ = 0.5 * math.sqrt(E / RHO) / L  # first free-free axial mode [Hz]
TORSION_HZ = 0.5 * math.sqrt(E / (2.0 * 1.33 * RHO)) / L  # G = E / 2.66 (nu = 0.33)
PAIR_ANGLE = math.radians(30.0)
X = np.linspace(0.0, L, 71)  # grid points [m]

HERE = Path(__file__).resolve().parent
OUT = HERE.parent / "tests" / "data"


def bending_mode(n: int, x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Frequency [Hz], mass-normalised shape [1/kg^0.5] and slope [1/(m kg^0.5)] of
    free-free bending mode ``n`` (1, 2, 3) of the uniform beam (Blevins Table 8-1)."""
    bl = BETA_L[n - 1]
    b = bl / L
    sig = (math.cosh(bl) - math.cos(bl)) / (math.sinh(bl) - math.sin(bl))
    w = np.cosh(b * x) + np.cos(b * x) - sig * (np.sinh(b * x) + np.sin(b * x))
    dw = b * (np.sinh(b * x) - np.sin(b * x) - sig * (np.cosh(b * x) + np.cos(b * x)))
    f = bl**2 / (2.0 * math.pi * L**2) * math.sqrt(EI / MU)
    # the shape's mean square over the length is 1 (Blevins), so mass-normalising divides
    # by sqrt(MASS)
    return f, w / math.sqrt(MASS), dw / math.sqrt(MASS)


def modes() -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues [rad^2/s^2] (n_modes,) and eigenvectors (n_modes, n_grid, 6) [T1 T2 T3
    in 1/kg^0.5, R1 R2 R3 in rad/(m kg^0.5)], ascending frequency."""
    n = X.shape[0]
    vecs, freqs = [], []
    xc = X - L / 2.0
    i_pitch = MASS * L**2 / 12.0
    for k in range(3):  # rigid translations
        v = np.zeros((n, 6))
        v[:, k] = 1.0 / math.sqrt(MASS)
        vecs.append(v)
        freqs.append(0.0)
    v = np.zeros((n, 6))  # roll about the axis (unit polar inertia scale)
    v[:, 3] = 1.0 / math.sqrt(RHO * POLAR * L)
    vecs.append(v)
    freqs.append(0.0)
    for lat, rot, sign in ((1, 5, 1.0), (2, 4, -1.0)):  # yaw, pitch about the centre
        v = np.zeros((n, 6))
        v[:, lat] = xc / math.sqrt(i_pitch)
        v[:, rot] = sign / math.sqrt(i_pitch)
        vecs.append(v)
        freqs.append(0.0)
    axial = np.zeros((n, 6))
    axial[:, 0] = math.sqrt(2.0 / MASS) * np.cos(math.pi * X / L)
    torsion = np.zeros((n, 6))
    torsion[:, 3] = math.sqrt(2.0 / (RHO * POLAR * L)) * np.cos(math.pi * X / L)
    vecs += [axial, torsion]
    freqs += [AXIAL_HZ, TORSION_HZ]
    for m in (1, 2, 3):
        f, w, dw = bending_mode(m, X)
        y = np.zeros((n, 6))
        y[:, 1], y[:, 5] = w, dw  # along y, rotation about +z: dy/dx = R3
        z = np.zeros((n, 6))
        z[:, 2], z[:, 4] = w, -dw  # along z, rotation about +y: dz/dx = -R2
        c, s = math.cos(PAIR_ANGLE), math.sin(PAIR_ANGLE)
        vecs += [c * y + s * z, -s * y + c * z]
        freqs += [f, f]
    order = np.argsort(freqs, kind="stable")
    freqs = [freqs[i] for i in order]
    vecs = [vecs[i] for i in order]
    eig = (2.0 * math.pi * np.asarray(freqs)) ** 2
    return eig, np.stack(vecs)


def bdf_model():  # noqa: ANN201 (a pyNastran BDF)
    """The beam's NASTRAN deck (pyNastran BDF): grids, bars, section, material, EIGRL."""
    from pyNastran.bdf.bdf import BDF
    from pyNastran.bdf.case_control_deck import CaseControlDeck

    model = BDF(debug=None)
    model.sol = 103
    model.case_control_deck = CaseControlDeck(["SUBCASE 1", "METHOD = 1",
                                               "DISPLACEMENT(PLOT) = ALL", "BEGIN BULK"])
    for i, x in enumerate(X):
        model.add_grid(i + 1, [float(x), 0.0, 0.0])
    for i in range(X.shape[0] - 1):
        model.add_cbar(i + 1, 1, [i + 1, i + 2], x=[0.0, 1.0, 0.0], g0=None)
    model.add_pbar(1, 1, A=AREA, i1=INERTIA, i2=INERTIA, j=POLAR)
    model.add_mat1(1, E, None, 0.33, rho=RHO)
    model.add_eigrl(1, nd=14, norm="MASS")
    model.add_param("POST", [-1])
    return model


def main() -> None:
    """Write the BDF deck and the OP2 eigenvectors into tests/data."""
    from flexlv.model.modes_io import _op2_class

    _op2_class(OUT)  # pyNastran 1.4 under numpy >= 2.4 (docs/decisions.md #60)
    from cpylog import SimpleLogger
    from pyNastran.op2.op2_geom import OP2Geom
    from pyNastran.op2.tables.oug.oug_eigenvectors import RealEigenvectorArray

    model = bdf_model()
    model.write_bdf(str(OUT / "free_free_beam.bdf"))
    eig, data = modes()
    n = X.shape[0]
    node_gridtype = np.column_stack([np.arange(1, n + 1), np.ones(n, int)]).astype("int32")
    vectors = RealEigenvectorArray.add_modal_case(
        "OUGV1", node_gridtype, data.astype("float32"), 1, np.arange(1, eig.shape[0] + 1),
        eig, np.sqrt(eig) / (2.0 * math.pi), is_sort1=True,
        title="free-free uniform beam, analytic modes (tools/make_op2_example.py)")
    vectors.table_code = 7  # eigenvectors (1 would read back as static displacements)
    vectors.data_code["table_code"] = 7
    op2 = OP2Geom(log=SimpleLogger(level="error"))
    op2.nodes = model.nodes
    op2.eigenvectors[1] = vectors
    op2.write_op2(str(OUT / "free_free_beam.op2"), post=-1, endian=b"<",
                  nastran_format="msc")
    print(f"EI = {EI:.6g} N m^2; bending {[round(bending_mode(m, X)[0], 4) for m in (1, 2, 3)]}"
          f" Hz; axial {AXIAL_HZ:.4f} Hz, torsion {TORSION_HZ:.4f} Hz -> {OUT}")


if __name__ == "__main__":
    main()
