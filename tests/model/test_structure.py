"""Structural dynamics: beam finite elements, mass model, and the Falcon 9 bending modes.

What each check rests on (docs/testing.md): the uniform beam against the textbook
characteristic equation with the element's known h^4 error; the modes of the vehicles
against an independent Rayleigh-Ritz solver of the beam built in the test from the vehicle
file's raw fields (tests/beam_oracles.py: no flexlv code, no flexlv mass layout) at fuel
fractions the stiffness was not fitted at; the mass model against the paper's table literals. The
frequencies at the fit's own fuel fraction are calibration checks (marked).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from beam_oracles import beam_totals, ritz_modes, vehicle_beam
from flexlv.model.beam import free_free_modes, sample
from flexlv.model.build import vehicle_modes
from flexlv.model.modal import modal_analysis
from flexlv.model.structure import (
    beam_mode_set,
    beam_modes,
    mass_distribution,
    plane_vectors,
)
from flexlv.model.vehicle import load_vehicle

# Free-free uniform Euler-Bernoulli beam: beta_n L are the roots of cos(x) cosh(x) = 1
# (Blevins, "Formulas for natural frequency and mode shape", Table 8-1: 4.730041, 7.853205,
# 10.995608; Meirovitch, Elements of Vibration Analysis, sec. 7.4), solved here to 1e-12,
# omega_n = (beta_n L)^2 sqrt(EI / (mu L^4)).
BETA_L = np.array([brentq(lambda x: np.cos(x) * np.cosh(x) - 1.0, lo, hi, xtol=1e-13)
                   for lo, hi in ((4.0, 5.0), (7.5, 8.2), (10.5, 11.5))])

def test_textbook_roots() -> None:
    np.testing.assert_allclose(BETA_L, [4.730041, 7.853205, 10.995608], atol=1e-6)


@pytest.mark.parametrize("n_elements", [20, 70])
def test_uniform_free_free_beam_matches_textbook(n_elements: int) -> None:
    """Hermite-cubic elements with consistent mass over-estimate an eigenvalue by
    O(h^{2(k+1-m)}) = O(h^4) (cubics, k = 3, for the 4th-order beam operator, m = 2;
    Strang & Fix, An Analysis of the Finite Element Method, ch. 6), with the leading term
    ``(beta h)^4 / 720`` for the uniform free-free beam, so beta L is high by a quarter of
    that, ``(beta h)^4 / 2880``. The computed error must be that
    prediction to 5 % (the next term is O(h^6)), plus 2e-8 of round-off (the eigenvalues
    are ~1e8 times the smallest rigid-body residue): this pins the convergence order, not
    just a bound."""
    L, EI, mu = 70.0, 2.0e11, 8000.0
    s = np.linspace(0.0, L, n_elements + 1)
    modes = free_free_modes(s, np.full(n_elements, EI), np.full(n_elements, mu), n_modes=5)
    beta_l = np.sqrt(modes.omega[2:] * np.sqrt(mu * L**4 / EI))
    predicted = (BETA_L / n_elements) ** 4 / 2880.0
    np.testing.assert_allclose(beta_l / BETA_L - 1.0, predicted, rtol=0.05, atol=2e-8)
    assert modes.omega[0] == 0.0 and modes.omega[1] == 0.0  # two rigid-body modes


def test_modes_are_mass_normalised() -> None:
    s = np.linspace(0.0, 50.0, 41)
    rng = np.random.default_rng(3)
    mu = rng.uniform(500.0, 5000.0, 40)
    ei = rng.uniform(1e9, 1e10, 40)
    pm = np.zeros(41)
    pm[-1] = 2000.0
    modes = free_free_modes(s, ei, mu, point_mass=pm, n_modes=6)
    g = modes.vectors.T @ modes.mass_matrix @ modes.vectors
    assert np.max(np.abs(g - np.eye(6))) < 1e-9
    assert np.isclose(modes.orthonormality_error(), np.max(np.abs(g - np.eye(6))))
    # the elastic modes carry no net momentum or angular momentum (orthogonal to the two
    # rigid-body modes): sum of m w = 0 and sum of m w s = 0 with the mass matrix
    ones = np.zeros(2 * 41)
    ones[0::2] = 1.0
    rot = np.zeros(2 * 41)
    rot[0::2] = s
    rot[1::2] = 1.0
    # scale: each product is a sum of terms of order sqrt(total mass ~ 1e5 kg) ~ 300 kg^0.5;
    # 1e-6 kg^0.5 is round-off of the eigensolver relative to that
    for k in range(2, 6):
        assert abs(ones @ modes.mass_matrix @ modes.vectors[:, k]) < 1e-6
        assert abs(rot @ modes.mass_matrix @ modes.vectors[:, k]) < 1e-5


def test_sample_reproduces_nodal_values_and_interpolates_cubically() -> None:
    """At a node ``sample`` returns the nodal values; between nodes it must be the cubic
    Hermite interpolant of the element (w = H1 w_i + l H2 t_i + H3 w_j + l H4 t_j with
    H1 = 1 - 3x^2 + 2x^3, H2 = x - 2x^2 + x^3, H3 = 3x^2 - 2x^3, H4 = x^3 - x^2, the
    beam element's shape functions in any FE text, e.g. Cook, Malkus & Plesha, Concepts
    and Applications of Finite Element Analysis), written out here independently, and
    its derivative. A check at a node alone would pass for linear interpolation too."""
    s = np.linspace(0.0, 10.0, 11)
    modes = free_free_modes(s, np.full(10, 1e6), np.full(10, 10.0), n_modes=4)
    w, t = sample(modes.stations, modes.shapes, modes.slopes, 3.0)
    np.testing.assert_allclose(w, modes.shapes[:, 3], atol=1e-14)
    np.testing.assert_allclose(t, modes.slopes[:, 3], atol=1e-14)
    for station in (3.25, 3.5, 6.9, 0.1, 9.95):
        i = int(np.floor(station))
        x, l = station - s[i], s[i + 1] - s[i]
        xi = x / l
        wi, ti = modes.shapes[:, i], modes.slopes[:, i]
        wj, tj = modes.shapes[:, i + 1], modes.slopes[:, i + 1]
        w_ref = ((1 - 3 * xi**2 + 2 * xi**3) * wi + l * (xi - 2 * xi**2 + xi**3) * ti
                 + (3 * xi**2 - 2 * xi**3) * wj + l * (xi**3 - xi**2) * tj)
        t_ref = ((-6 * xi + 6 * xi**2) / l * wi + (1 - 4 * xi + 3 * xi**2) * ti
                 + (6 * xi - 6 * xi**2) / l * wj + (3 * xi**2 - 2 * xi) * tj)
        w, t = sample(modes.stations, modes.shapes, modes.slopes, station)
        scale = np.max(np.abs(modes.shapes), axis=1)
        np.testing.assert_allclose(w / scale, w_ref / scale, atol=1e-13)
        np.testing.assert_allclose(t / scale, t_ref / scale, atol=1e-13)
        # and it is not the chord: the elastic modes are curved inside an element
        chord = (1 - xi) * wi + xi * wj
        assert np.max(np.abs(w[2:] - chord[2:]) / scale[2:]) > 1e-4


@pytest.fixture(scope="module")
def falcon9():
    return load_vehicle("falcon9")


# paper, Table "Estimated inertial data at different fuel conditions" (table:InertialData),
# literals as printed: fuel fraction, mass [kg], CG from the nose [mm], Jxx, Jyy = Jzz [kg m^2]
PAPER_INERTIAL_TABLE = (
    (1.00, 581726.686, 38192.31, 1.516e6, 2.545e8),
    (0.75, 511784.213, 38939.239, 1.408e6, 2.516e8),
    (0.50, 441841.74, 38542.382, 1.299e6, 2.506e8),
    (0.25, 371899.268, 36340.671, 1.191e6, 2.388e8),
    (0.00, 301956.795, 31093.342, 1.083e6, 1.94e8),
)


# calibration: the 3x3 correction forces mass, CG and inertia to this table
@pytest.mark.calibration
@pytest.mark.parametrize("row", PAPER_INERTIAL_TABLE, ids=lambda r: f"fuel{r[0]:g}")
def test_mass_model_matches_the_paper_table(falcon9, row: tuple) -> None:
    """The beam's mass, CG and pitch inertia (line and point masses about the CG plus the
    section rotary inertia, Jxx/2) equal the paper's table literals at each fuel condition.
    The reference is the printed table, not the vehicle file, so a typo in the file or a
    correction that misses its target both fail. Tolerance: the correction is an exact 3x3
    solve, so round-off (1e-10 relative; the inertia sums 280 terms of 1e6..1e8)."""
    fuel, mass, cg_mm, jxx, jyy = row
    md = mass_distribution(falcon9, fuel)
    m, xcg, j = md.totals()
    assert m == pytest.approx(mass, rel=1e-10)
    assert xcg == pytest.approx(cg_mm / 1000.0, rel=1e-10)
    assert j == pytest.approx(jyy, rel=1e-9)
    assert np.sum(md.point_inertia) == pytest.approx(0.5 * jxx, rel=1e-9)
    assert np.all(md.line_density >= 0.0)
    # the correction factor the file documents ("within 0.79-1.11", two decimals)
    assert 0.785 <= md.correction_range[0] <= md.correction_range[1] < 1.115


@pytest.mark.calibration
def test_falcon9_bending_frequencies_hit_the_calibration_targets(falcon9) -> None:
    """Calibration check, not evidence of agreement: the stiffness taper was fitted
    (tools/calibrate_falcon9_structure.py, fsolve xtol 1e-12) so that these two frequencies
    at modes.reference_fuel_fraction = 0.5 are the paper's 4.293 and 11.559 Hz (Table
    "Frequency of 1st and 2nd Bending Mode"); the file keeps EI to 7 digits, i.e. 2.5e-7
    in frequency, so 1e-6 catches a drift of the model. The damping ratios are copied
    from the same table into the file. The independent checks of these modes are the
    Ritz comparisons below."""
    res = modal_analysis(falcon9)
    data = res.to_dict()
    by_plane = {p: [m["frequency_hz"] for m in data["modes"] if m["plane"] == p]
                for p in ("y", "z")}
    for plane in ("y", "z"):
        np.testing.assert_allclose(by_plane[plane], [4.293, 11.559], rtol=1e-6)
    assert data["orthonormality_error"] < 1e-6
    dampings = [m["damping"] for m in data["modes"]]
    assert dampings == [0.0145, 0.0145, 0.0147, 0.0147]  # paper, same table
    # the paper chose the sensor station "where deflection is minimum for first mode":
    # the first mode's displacement at 15 m is small next to its nozzle displacement
    # (independent of the fit: the shape, not its frequency)
    first = data["modes"][0]
    assert abs(first["phi_sensor"]) < 0.15 * abs(first["phi_nozzle"])


FALCON9_TOML = Path(__file__).resolve().parents[2] / "src/flexlv/model/vehicles/falcon9.toml"


def _ritz_of(vf, fuel: float, degree: int = 40):
    """flexlv's modes of ``vf`` at ``fuel`` and the Ritz solution of the continuous beam
    built from falcon9.toml's raw fields."""
    modes, _ = beam_modes(vf, fuel, n_elastic=2)
    omega, shape = ritz_modes(vehicle_beam(FALCON9_TOML, fuel), degree)
    return modes, omega, shape


def _refined(vf, n_elements: int):
    """The vehicle file with its beam on ``n_elements`` elements."""
    return vf.model_copy(update={"structure": vf.structure.model_copy(
        update={"n_elements": n_elements})})


# Tolerances of the Ritz comparisons, from the two methods' own errors. The oracle solves
# the continuous beam of the file (tests/beam_oracles.py: layout, fill and correction to
# the table built from the TOML's raw fields); flexlv's 140-element mesh (h = 0.5 m) puts
# every break of Falcon 9's layout on a node (segment ends on whole metres, the tanks'
# fill levels at fuel fractions 0, 0.25, ..., 1 on half metres, the engines at 68.5 m),
# so what separates them is the FE's sampling of the smooth coefficients inside an
# element (EI's linear taper and the correction factor at the midpoint, the rotary
# inertia at the nodes): an O(h^2) error, (h / L)^2 = 5.1e-5 with an O(1) constant
# (measured at most 2.1e-5, at 25 % fuel), plus the Hermite elements' own h^4 error
# (below 1e-8 here, test_uniform_free_free_beam_matches_textbook) and the Ritz
# truncation (degree 40 against 60: below 7e-7 at these fuel fractions). 5e-5 allows
# that sampling error with its constant up to 1; the engines' 4.2 t point mass left out
# moves the frequencies by 2e-4 to 2e-3, a tank filled from its forward end by more.
# That the gap is the mesh's, not the layout's, is checked by refining: on 280 elements
# it must fall as h^2 (by 4; 0.375 of it allowed), to within 2e-6, the round-off of the
# 562-dof eigenproblem: machine epsilon times the ratio of its largest to its first
# elastic eigenvalue, ~2e10 (720 EI / (mu h^4) against (2 pi 4.3 Hz)^2), halved for a
# frequency. Shapes converge as the square root of the eigenvalue error, but the O(h^2)
# sampling perturbs them at first order, as it does the eigenvalues: the nozzle
# displacement agrees to 3.5e-5 (1e-4 allowed), the sensor slope to 2.1e-5 of the mode's
# largest slope (1e-4), the slope ratio to 6e-6 (1e-4), the nodes to well under 1 mm; all
# fall by about 4 on 280 elements.
RITZ_FREQ_RTOL = 5e-5
ROUND_OFF_280 = 2e-6


@pytest.mark.parametrize("fuel", [1.0, 0.75, 0.25, 0.0])
def test_falcon9_off_reference_frequencies_match_an_independent_solver(falcon9, fuel) -> None:
    """Independent check: at fuel fractions the stiffness was not fitted at (only 0.5 was),
    the first two bending frequencies of flexlv's FE equal a Rayleigh-Ritz solution (global
    Legendre polynomials, tests/beam_oracles.py) of the continuous beam that falcon9.toml's
    raw ``[structure]`` and ``[mass_properties]`` fields describe, built in the test
    without flexlv's mass layout; and the gap falls as h^2 when the mesh is refined (the
    FE's sampling, not a different beam). Reference values for a reader: at 100 % fuel
    3.595 and 10.597 Hz, at 0 % 5.688 and 22.181 Hz (the heavy nose then dominates the
    second mode)."""
    modes, omega, _ = _ritz_of(falcon9, fuel)
    gap = np.abs(modes.omega[2:4] / omega[2:4] - 1.0)
    assert np.all(gap <= RITZ_FREQ_RTOL), gap
    assert modes.omega[0] == 0.0 and omega[0] < 1e-3 * omega[2]
    fine, _ = beam_modes(_refined(falcon9, 280), fuel, n_elastic=2)
    gap_fine = np.abs(fine.omega[2:4] / omega[2:4] - 1.0)
    assert np.all(gap_fine <= 0.375 * gap + ROUND_OFF_280), (gap, gap_fine)


def test_oracle_beam_equals_the_mass_table(falcon9) -> None:
    """The oracle's own beam meets the table it is corrected to (mass, CG, pitch inertia
    with Jxx/2 of section rotary inertia): the test's correction is right before it is
    used as a reference. Round-off of a 3x3 solve: 1e-10."""
    for fuel, mass, cg_mm, _jxx, jyy in PAPER_INERTIAL_TABLE:
        m, xcg, j = beam_totals(vehicle_beam(FALCON9_TOML, fuel))
        assert (m, xcg, j) == pytest.approx((mass, cg_mm / 1000.0, jyy), rel=1e-10)


def test_falcon9_mode_shapes_at_nozzle_and_sensor_match_an_independent_solver(falcon9) -> None:
    """Independent structural check of what the modal gains are built from: the unscaled
    nozzle displacement phi_T and sensor slope sigma_G of both modes at the reference fuel
    fraction (shape_scale multiplies both of a mode alike, so their ratio, and the nodes,
    are not fitted), and the node positions, against the Rayleigh-Ritz solution."""
    modes, _, shape = _ritz_of(falcon9, falcon9.modes.reference_fuel_fraction)
    shapes, slopes = modes.shapes[2:4], modes.slopes[2:4]
    wn, _ = sample(modes.stations, shapes, slopes, 70.0)
    _, ts = sample(modes.stations, shapes, slopes, 15.0)
    slope_scale = np.max(np.abs(slopes), axis=1)
    np.testing.assert_allclose(wn, shape(70.0, 0)[0, 2:4], rtol=1e-4)
    np.testing.assert_allclose(ts / slope_scale, shape(15.0, 1)[0, 2:4] / slope_scale,
                               atol=1e-4)
    np.testing.assert_allclose(ts / wn, shape(15.0, 1)[0, 2:4] / shape(70.0, 0)[0, 2:4],
                               rtol=1e-4)
    xs = np.linspace(0.0, 70.0, 1401)
    first_nodes = []
    for k in range(2):
        y = shape(xs, 0)[:, 2 + k]
        idx = np.flatnonzero(np.sign(y[:-1]) != np.sign(y[1:]))
        nodes_ritz = [brentq(lambda x, k=k: shape(x, 0)[0, 2 + k], xs[i], xs[i + 1])
                      for i in idx]
        nodes_fe = [brentq(lambda x, k=k: sample(modes.stations, shapes[k:k + 1],
                                                 slopes[k:k + 1], x)[0][0], xs[i], xs[i + 1])
                    for i in idx]
        assert len(nodes_ritz) == k + 2  # a free-free bending mode n has n + 1 nodes
        np.testing.assert_allclose(nodes_fe, nodes_ritz, atol=1e-3)
        first_nodes = first_nodes or nodes_ritz
    # first mode nodes: 14.11 m and 60.27 m; the sensor at 15 m sits within a metre of the
    # forward node, where the paper put it ("where deflection is minimum for first mode")
    assert abs(first_nodes[0] - 15.0) < 1.0


def test_plane_vectors_follow_the_right_hand_rule() -> None:
    # hand-worked: with body x = x_cg - s, a displacement w(s) = c s along body y has
    # dy/dx_body = -c, so the section turns by -c about body z; along body z,
    # dz/dx_body = -c turns it by +c about body y (R_y(theta) maps x to x - theta z).
    phi, sig = plane_vectors("y", 2.0, 0.5)
    np.testing.assert_array_equal(phi, [0.0, 2.0, 0.0])
    np.testing.assert_array_equal(sig, [0.0, 0.0, -0.5])
    phi, sig = plane_vectors("z", 2.0, 0.5)
    np.testing.assert_array_equal(phi, [0.0, 0.0, 2.0])
    np.testing.assert_array_equal(sig, [0.0, 0.5, 0.0])


def test_fuel_varying_modes_stiffen_as_propellant_burns(falcon9) -> None:
    """Lighter vehicle, same stiffness: the first bending frequency rises as fuel burns (the
    paper's reason why notch filters are fragile). Each fuel node of the table is checked
    against the independent Ritz solver; the node at 0.5 is the calibration target."""
    vf = falcon9.model_copy(update={"modes": falcon9.modes.model_copy(
        update={"variation": "fuel"})})
    ms = beam_mode_set(vf)
    assert ms.fuel_nodes.tolist() == [0.0, 0.25, 0.5, 0.75, 1.0]
    f1 = ms.omega[:, 0] / (2 * np.pi)
    assert np.all(np.diff(f1) < 0)  # ascending fuel -> descending frequency
    for i, fuel in enumerate(ms.fuel_nodes):
        _, omega, _ = _ritz_of(falcon9, float(fuel))
        np.testing.assert_allclose(ms.omega[i, [0, 2]], omega[2:4], rtol=RITZ_FREQ_RTOL)
    # shapes keep their sign from node to node (no sign flips in the interpolated tables)
    assert np.all(np.sign(ms.phi_nozzle[:, 0, 1]) == np.sign(ms.phi_nozzle[0, 0, 1]))


@pytest.mark.calibration
def test_vehicle_modes_fixed_is_one_node(falcon9) -> None:
    """The fixed mode set is the reference fuel fraction's; its frequencies are the fit's
    targets (calibration, 1e-6 as above), repeated in the two planes."""
    ms = vehicle_modes(falcon9)
    assert ms.n_modes == 4 and ms.planes == ("y", "z", "y", "z")
    assert ms.fuel_nodes.shape == (1,)
    np.testing.assert_allclose(ms.omega[0] / (2 * np.pi), [4.293, 4.293, 11.559, 11.559],
                               rtol=1e-6)


def test_a_gap_in_the_mass_layout_is_refused_clearly(falcon9) -> None:
    # deleting the 13-27 m segment leaves massless elements: a singular mass matrix, so the
    # layout is refused with the file's field named instead of a LinAlgError
    from flexlv.errors import VehicleFileError

    st = falcon9.structure
    vf = falcon9.model_copy(update={"structure": st.model_copy(
        update={"segment": [st.segment[0]] + list(st.segment[2:])})})
    with pytest.raises(VehicleFileError, match="no mass between 13 m and 27 m") as info:
        vehicle_modes(vf, "gap.toml")
    assert info.value.field == "structure.segment" and "gap.toml" in str(info.value)
