"""Structural dynamics: beam finite elements, mass model, and the Falcon 9 bending modes."""

from __future__ import annotations

import numpy as np
import pytest

from flexlv.analysis.modal import modal_analysis
from flexlv.model.beam import free_free_modes, sample
from flexlv.model.build import vehicle_modes
from flexlv.model.structure import beam_mode_set, mass_distribution, plane_vectors, table_properties
from flexlv.model.vehicle import load_vehicle

# Free-free uniform Euler-Bernoulli beam: beta_n L = 4.730, 7.853, 10.996 (Blevins, "Formulas
# for natural frequency and mode shape", Table 8-1; also Meirovitch, Elements of Vibration
# Analysis, sec. 7.4), omega_n = (beta_n L)^2 sqrt(EI / (mu L^4)).
BETA_L = np.array([4.730041, 7.853205, 10.995608])


@pytest.mark.parametrize("n_elements", [20, 70])
def test_uniform_free_free_beam_matches_textbook(n_elements: int) -> None:
    L, EI, mu = 70.0, 2.0e11, 8000.0
    s = np.linspace(0.0, L, n_elements + 1)
    modes = free_free_modes(s, np.full(n_elements, EI), np.full(n_elements, mu), n_modes=5)
    beta_l = np.sqrt(modes.omega[2:] * np.sqrt(mu * L**4 / EI))
    # 0.5 % is the tolerance; cubic elements converge as h^4, so 20 elements are
    # already far inside it
    np.testing.assert_allclose(beta_l, BETA_L, rtol=5e-3)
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
    s = np.linspace(0.0, 10.0, 11)
    modes = free_free_modes(s, np.full(10, 1e6), np.full(10, 10.0), n_modes=4)
    w, t = sample(modes.stations, modes.shapes, modes.slopes, 3.0)
    np.testing.assert_allclose(w, modes.shapes[:, 3], atol=1e-14)
    np.testing.assert_allclose(t, modes.slopes[:, 3], atol=1e-14)


@pytest.fixture(scope="module")
def falcon9():
    return load_vehicle("falcon9")


@pytest.mark.parametrize("fuel", [1.0, 0.75, 0.5, 0.25, 0.0])
def test_mass_model_matches_the_paper_table(falcon9, fuel: float) -> None:
    # paper, Table "Estimated inertial data": the beam's mass, CG and pitch inertia (plus the
    # section rotary inertia, Jxx/2) must equal the table at each fuel condition
    md = mass_distribution(falcon9, fuel)
    m, xcg, j = md.totals()
    m_t, xcg_t, jxx_t, jyy_t = table_properties(falcon9, fuel)
    assert m == pytest.approx(m_t, rel=1e-10)
    assert xcg == pytest.approx(xcg_t, rel=1e-10)
    assert j == pytest.approx(jyy_t, rel=1e-9)
    assert np.all(md.line_density >= 0.0)
    assert 0.5 < md.correction_range[0] <= md.correction_range[1] < 1.5


def test_falcon9_bending_frequencies_are_the_papers(falcon9) -> None:
    # paper, Table "Frequency of 1st and 2nd Bending Mode": 4.293 Hz and 11.559 Hz,
    # tolerance 0.5 % (issue); the stiffness was calibrated at the reference fuel fraction
    res = modal_analysis(falcon9)
    data = res.to_dict()
    by_plane = {p: [m["frequency_hz"] for m in data["modes"] if m["plane"] == p]
                for p in ("y", "z")}
    for plane in ("y", "z"):
        np.testing.assert_allclose(by_plane[plane], [4.293, 11.559], rtol=5e-3)
        # the calibration hits them to 1e-6; 0.1 % catches a silent drift of the model
        np.testing.assert_allclose(by_plane[plane], [4.293, 11.559], rtol=1e-3)
    assert data["orthonormality_error"] < 1e-6
    dampings = [m["damping"] for m in data["modes"]]
    assert dampings == [0.0145, 0.0145, 0.0147, 0.0147]  # paper, same table
    # the paper chose the sensor station "where deflection is minimum for first mode":
    # the first mode's displacement at 15 m is small next to its nozzle displacement
    first = data["modes"][0]
    assert abs(first["phi_sensor"]) < 0.15 * abs(first["phi_nozzle"])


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
    # lighter vehicle, same stiffness: the first bending frequency rises as fuel burns
    # (the paper's reason why notch filters are fragile)
    vf = falcon9.model_copy(update={"modes": falcon9.modes.model_copy(
        update={"variation": "fuel"})})
    ms = beam_mode_set(vf)
    assert ms.fuel_nodes.tolist() == [0.0, 0.25, 0.5, 0.75, 1.0]
    f1 = ms.omega[:, 0] / (2 * np.pi)
    assert np.all(np.diff(f1) < 0)  # ascending fuel -> descending frequency
    assert f1[2] == pytest.approx(4.293, rel=5e-3)
    # shapes keep their sign from node to node (no sign flips in the interpolated tables)
    assert np.all(np.sign(ms.phi_nozzle[:, 0, 1]) == np.sign(ms.phi_nozzle[0, 0, 1]))


def test_vehicle_modes_fixed_is_one_node(falcon9) -> None:
    ms = vehicle_modes(falcon9)
    assert ms.n_modes == 4 and ms.planes == ("y", "z", "y", "z")
    assert ms.fuel_nodes.shape == (1,)
    np.testing.assert_allclose(ms.omega[0] / (2 * np.pi), [4.293, 4.293, 11.559, 11.559],
                               rtol=5e-3)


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
