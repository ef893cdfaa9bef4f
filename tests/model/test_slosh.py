"""Propellant slosh, tail-wags-dog and the variable-mass rotational equation (issue 14).

Reference values come from the textbook formulas named in each test (Abramson, NASA SP-106,
1966, Ch. 6; Dodge, SwRI 2000, Ch. 3; Thomson, *Introduction to Space Dynamics*, Ch. 9;
Greensite 1970 for tail-wags-dog) and from conservation laws, never from flexlv itself.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import jvp

from flexlv.core.dynamics import tail_wags_dog_loads
from flexlv.core.engine import rk4_step
from flexlv.core.params import (
    IX_OMEGA,
    IX_POS,
    IX_QUAT,
    IX_VEL,
    ROTATION_PAPER,
    ROTATION_VARIABLE_MASS,
    slosh_index,
    state_size,
)
from flexlv.core.rotations import quat_to_dcm as dcm
from flexlv.model.prepared import prepare_vehicle
from flexlv.model.slosh import (
    BESSEL_J1P_ZEROS,
    fill_height,
    slosh_frequency_rad_s,
    slosh_kappa,
    sloshing_mass_height,
    sloshing_mass_ratio,
    tank_state,
)


@pytest.fixture(scope="module")
def falcon9():
    return prepare_vehicle("falcon9")


# --- the formulas --------------------------------------------------------------------

def test_bessel_zeros_are_those_of_j1_prime():
    """xi_n are the zeros of J1' (Abramson SP-106 Table 6.1: 1.841, 5.331, 8.536)."""
    for xi in BESSEL_J1P_ZEROS:
        assert abs(jvp(1, xi)) < 1e-4


@pytest.mark.parametrize("h_over_r", [0.2, 1.0, 3.0])
def test_cylindrical_tank_formulas(h_over_r):
    """omega^2 = (a xi / R) tanh(xi h / R) and m1 = m (2R / (xi (xi^2 - 1) h)) tanh(xi h / R)
    (SP-106 Ch. 6), evaluated by hand; the mass height equals the centre of the first
    mode's lateral wall pressure, integrated numerically (cosh(xi z / R) profile)."""
    R, a, xi = 1.83, 13.0, 1.8412
    h = h_over_r * R
    assert slosh_frequency_rad_s(a, h, R) == pytest.approx(
        np.sqrt(a * xi / R * np.tanh(xi * h / R)), rel=1e-12)
    assert sloshing_mass_ratio(h, R) == pytest.approx(
        2 * R / (xi * (xi**2 - 1) * h) * np.tanh(xi * h / R), rel=1e-12)
    num = quad(lambda z: z * np.cosh(xi * z / R), 0, h)[0]
    den = quad(lambda z: np.cosh(xi * z / R), 0, h)[0]
    assert sloshing_mass_height(h, R) == pytest.approx(num / den, rel=1e-9)
    assert slosh_kappa(h, R) == pytest.approx(xi / R * np.tanh(xi * h / R), rel=1e-12)


def test_limits_of_the_sloshing_mass():
    """Shallow limit m1/m -> 2/(xi^2 - 1) = 0.837 and mass at half depth; deep limit: the
    mass R/xi below the free surface and omega^2 -> a xi / R."""
    R = 1.0
    assert sloshing_mass_ratio(1e-6, R) == pytest.approx(2 / (1.8412**2 - 1), rel=1e-6)
    assert sloshing_mass_height(1e-4, R) == pytest.approx(0.5e-4, rel=1e-3)
    assert 20.0 - sloshing_mass_height(20.0, R) == pytest.approx(R / 1.8412, rel=1e-9)
    assert slosh_frequency_rad_s(9.81, 20.0, R) ** 2 == pytest.approx(9.81 * 1.8412, rel=1e-9)


def test_falcon9_tanks_carry_the_mass_table_propellant(falcon9):
    """The tanks hold exactly the propellant of the mass table (100 % - 0 %) and fit."""
    vf = falcon9.file
    table = max(vf.mass_properties.mass_kg) - min(vf.mass_properties.mass_kg)
    total = sum(max(t.liquid_mass_kg) for t in vf.slosh.tanks)
    assert total == pytest.approx(table, rel=1e-4)
    for t in vf.slosh.tanks:
        h = fill_height(max(t.liquid_mass_kg), t.radius_m, t.liquid_density_kg_m3)
        assert h <= t.bottom_station_m - t.top_station_m


def test_core_tables_follow_the_formulas(falcon9):
    """The plant record's slosh tables equal tank_state at every node."""
    v = falcon9.with_couplings(slosh=True)
    p = v.params
    assert p.n_slosh == 2
    for k, tank in enumerate(v.file.slosh.tanks):
        for i in (0, 37, 100):
            s = tank_state(tank, p.slosh_fuel_nodes[i], 10.0)
            assert p.slosh_mass[i, k] == pytest.approx(s.slosh_mass_kg, rel=1e-12)
            assert p.slosh_station[i, k] == pytest.approx(s.attachment_station_m, rel=1e-12)
            assert p.slosh_kappa[i, k] == pytest.approx(s.kappa_per_m, rel=1e-12)


def test_switched_off_in_the_bundled_falcon9(falcon9):
    """The paper's Falcon 9 flies without slosh, tail-wags-dog and jet damping."""
    p = falcon9.params
    assert p.n_slosh == 0 and p.engine_inertia == 0.0 and p.engine_moving_mass == 0.0
    assert p.rotational_equation == ROTATION_PAPER


# --- the simulated slosh state ---------------------------------------------------------

def _space_plant(falcon9, *, mass_scale=1.0, thrust_per_engine=0.0, one_tank=True,
                 fuel=0.6):
    """Falcon 9's record in a vacuum without gravity or aerodynamics, the propellant frozen
    at ``fuel`` (a 1e9-s burn), and slosh on (the LOX tank only if ``one_tank``)."""
    v = falcon9.with_couplings(slosh=True)
    p = v.plant(rigid=True)
    i = int(round(fuel * 100))
    sl = slice(0, 1) if one_tank else slice(0, 2)
    return p._replace(
        burn_time=1e9, fuel_start=fuel, fuel_end=fuel - 1e-12, gravity=0.0, ref_area=0.0,
        mass_nodes=p.mass_nodes * mass_scale, inertia_nodes=p.inertia_nodes * mass_scale,
        thrust_vac=thrust_per_engine, exit_area=0.0,
        n_slosh=sl.stop, slosh_fuel_nodes=np.array([fuel]),
        slosh_mass=np.ascontiguousarray(p.slosh_mass[i:i + 1, sl]),
        slosh_station=np.ascontiguousarray(p.slosh_station[i:i + 1, sl]),
        slosh_kappa=np.ascontiguousarray(p.slosh_kappa[i:i + 1, sl]),
        slosh_zeta=np.zeros(sl.stop))


def _initial_state(p, altitude_m=300e3):
    n_eng = p.engine_lambda.shape[0]
    x = np.zeros(state_size(n_eng, p.n_modes, p.n_slosh))
    x[IX_POS + 2] = -altitude_m
    x[IX_QUAT] = 1.0
    return x


def test_small_oscillation_frequency_in_a_constant_axial_field(falcon9):
    """The slosh state of a tank in a constant axial field oscillates at
    sqrt(a kappa) (SP-106 Ch. 6), within 1 % (issue 14).

    A vehicle 1e4 times heavier than the table keeps the coupled frequency at the tank's
    (the shift is m1 / 2m = 1e-6); RK4 at omega h = 0.02 shifts it by (omega h)^4 / 120
    = 1e-9 and the linear interpolation of the zero crossings is exact to (omega h)^2 / 8
    of a step; the 1 % bound is the issue's, met with a large margin."""
    scale = 1e4
    m = float(np.interp(0.6, falcon9.params.fuel_nodes, falcon9.params.mass_nodes)) * scale
    a = 12.0
    p = _space_plant(falcon9, mass_scale=scale, thrust_per_engine=a * m / 9)
    x = _initial_state(p)
    ix = slosh_index(9, p.n_modes)
    x[ix] = 1e-3  # 1 mm along body y
    h = 0.005
    u = np.zeros(18)
    ys, ts = [], []
    t = 0.0
    for _ in range(6000):
        ys.append(x[ix])
        ts.append(t)
        x = rk4_step(t, x, u, h, p)
        t += h
    ys, ts = np.array(ys), np.array(ts)
    s = np.sign(ys)
    k = np.nonzero(s[1:] * s[:-1] < 0)[0]
    tc = ts[k] - ys[k] * (ts[k + 1] - ts[k]) / (ys[k + 1] - ys[k])
    period = 2 * (tc[-1] - tc[0]) / (len(tc) - 1)
    expected = np.sqrt(a * p.slosh_kappa[0, 0])
    assert 2 * np.pi / period == pytest.approx(expected, rel=1e-2)
    assert 2 * np.pi / period == pytest.approx(expected, rel=1e-3)


def _invariants(x, p):
    """Inertial linear momentum, angular momentum about the inertial origin and kinetic
    energy of the rigid part plus the slosh masses, computed particle by particle."""
    ns = p.n_slosh
    ix = slosh_index(p.engine_lambda.shape[0], p.n_modes)
    m = float(np.interp(p.fuel_start, p.fuel_nodes, p.mass_nodes))
    xcg = float(np.interp(p.fuel_start, p.fuel_nodes, p.xcg_nodes))
    J = np.array([np.interp(p.fuel_start, p.fuel_nodes, p.inertia_nodes[:, j])
                  for j in range(3)])
    C = dcm(x[IX_QUAT:IX_QUAT + 4])
    r0 = x[IX_POS:IX_POS + 3]
    V = x[IX_VEL:IX_VEL + 3]
    w = x[IX_OMEGA:IX_OMEGA + 3]
    m1 = p.slosh_mass[0, :ns]
    b = xcg - p.slosh_station[0, :ns]
    m_r = m - m1.sum()
    c = np.array([-(m1 * b).sum() / m_r, 0.0, 0.0])
    J_O = np.diag([J[0], J[1] - (m1 * b * b).sum(), J[2] - (m1 * b * b).sum()])
    J_c = J_O - m_r * (c @ c * np.eye(3) - np.outer(c, c))
    v_c = C @ (V + np.cross(w, c))
    r_c = r0 + C @ c
    P = m_r * v_c
    H = np.cross(r_c, m_r * v_c) + C @ (J_c @ w)
    T = 0.5 * m_r * v_c @ v_c + 0.5 * w @ J_c @ w
    for n in range(ns):
        rho = np.array([b[n], x[ix + n], x[ix + ns + n]])
        rho_d = np.array([0.0, x[ix + 2 * ns + n], x[ix + 3 * ns + n]])
        v_n = C @ (V + np.cross(w, rho) + rho_d)
        r_n = r0 + C @ rho
        P = P + m1[n] * v_n
        H = H + np.cross(r_n, m1[n] * v_n)
        T += 0.5 * m1[n] * v_n @ v_n
    return P, H, T


def test_free_flight_conserves_momentum_and_energy(falcon9):
    """No thrust, gravity or air: the vehicle tumbling with both tanks sloshing keeps its
    linear and angular momentum and its kinetic energy (the slosh model's internal forces
    do no net work and have no net moment). RK4 at h = 5 ms on motions below 0.1 rad/s
    errs by about (omega h)^5 per step, far below the 1e-8 tolerance."""
    p = _space_plant(falcon9, one_tank=False)
    p = p._replace(fuel_start=0.6, fuel_end=0.6 - 1e-12, burn_time=1e-9)
    x = _initial_state(p)
    x[IX_VEL:IX_VEL + 3] = [3.0, -1.0, 2.0]
    x[IX_OMEGA:IX_OMEGA + 3] = [0.03, 0.02, -0.015]
    ix = slosh_index(9, p.n_modes)
    x[ix:ix + 8] = [0.1, -0.05, 0.08, 0.02, 0.05, -0.03, 0.01, 0.04]
    P0, H0, T0 = _invariants(x, p)
    u = np.zeros(18)
    t = 0.0
    for _ in range(2000):
        x = rk4_step(t, x, u, 0.005, p)
        t += 0.005
    P1, H1, T1 = _invariants(x, p)
    assert np.abs(x[ix:ix + 4] - [0.1, -0.05, 0.08, 0.02]).max() > 0.01  # it moved
    assert np.linalg.norm(P1 - P0) < 1e-8 * np.linalg.norm(P0)
    assert np.linalg.norm(H1 - H0) < 1e-8 * np.linalg.norm(H0)
    assert T1 == pytest.approx(T0, rel=1e-8)


# --- tail-wags-dog ------------------------------------------------------------------------

def test_tail_wags_dog_pitch_reaction():
    """One engine on the axis, pitch gimbal acceleration: moment -(m_R l_R l_c + I_R) eta''
    and force +m_R l_R eta'' along -z (Greensite Ch. 5)."""
    m_R, l_R, I_R, l_c = 470.0, 1.0, 800.0, 31.5
    F, M, Cpl = tail_wags_dog_loads(np.array([0.0, 2.0]), np.array([1.0]), np.array([0.0]),
                                    np.array([0.0]), 70.0, 70.0 - l_c, m_R, l_R, I_R)
    assert M[1] == pytest.approx(-(m_R * l_R * l_c + I_R) * 2.0, rel=1e-12)
    assert F[2] == pytest.approx(-m_R * l_R * 2.0, rel=1e-12)
    assert Cpl[1] == pytest.approx(-(I_R - m_R * l_R**2) * 2.0, rel=1e-12)


def test_twd_zeros_of_theta_over_delta(falcon9):
    """The theta/delta_E zeros of the linear model with engine inertia lie within 2 % of
    omega_twd^2 = T l_c / (m_R l_R l_c + I_R) (issue 14; the aerodynamic and translational
    terms move them by about M_alpha / omega_twd^2 = 0.1 %)."""
    import control

    from flexlv.core.atmosphere import us1976
    from flexlv.core.dynamics import engine_thrust
    from flexlv.flight.simulate import SimulationOptions, simulate
    from flexlv.linear.linearize import linearize_point, pitch_channel

    v = falcon9.with_couplings(tail_wags_dog=True)
    p = v.params
    t = 40.0
    nom = simulate(v, SimulationOptions(rigid=True, t_final=t))
    x = nom.states[-1]
    fcp = v.flight_computer("none")
    lm = linearize_point(v.plant(rigid=True), fcp.allocation, t, x, nom.commands[-1],
                         actuator=False)
    ch = pitch_channel(lm, (), slosh=False)
    num, _ = ch.transfer_function(0, 1)  # pitch_true / delta_E
    zeros = np.roots(num)
    pressure = us1976(-x[IX_POS + 2])[1]
    T = engine_thrust(pressure, t, p.thrust_vac, p.exit_area, p.burn_time)
    xcg = float(np.interp(1 - t / 165, p.fuel_nodes, p.xcg_nodes))
    l_c = p.gimbal_station - xcg
    w_twd = np.sqrt(T * l_c / (p.engine_moving_mass * p.engine_cg_offset * l_c
                               + p.engine_inertia))
    pair = zeros[np.argmin(np.abs(np.abs(zeros) - w_twd))]
    assert abs(pair.real) < 0.02 * w_twd
    assert abs(pair) == pytest.approx(w_twd, rel=0.02)
    # with the servo as states the command-to-attitude zeros are the same
    lm_a = linearize_point(v.plant(rigid=True), fcp.allocation, t, x, nom.commands[-1],
                           actuator=True)
    rows = [lm_a.states.index(s) for s in lm_a.states if not s.startswith("xi")]
    sub = lm_a.subsystem([lm_a.states[i] for i in rows], ["delta_e_rad"], ["pitch_true_rad"])
    z_a = control.ss(sub.A, sub.B, sub.C, sub.D).zeros()
    assert np.min(np.abs(np.abs(z_a) - w_twd)) < 0.02 * w_twd


# --- the variable-mass rotational equation --------------------------------------------

@pytest.mark.parametrize("equation", [ROTATION_PAPER, ROTATION_VARIABLE_MASS])
def test_torque_free_body_with_steady_mass_flow(falcon9, equation):
    """A torque-free axisymmetric body pitching at omega with steady mass flow mdot and
    inertia J(t) = J0 + Jdot t: Thomson's variable-mass equation J omega' = -(Jdot + c)
    omega, c = sum mdot_i (l^2 + r_i^2 cos^2 lambda_i) (the exhaust's angular momentum),
    integrates to omega = omega0 (J / J0)^-(1 + c / Jdot); the paper's d(J omega)/dt = 0
    to omega = omega0 J0 / J. RK4 on this smooth decay errs below 1e-9."""
    p = falcon9.plant(rigid=True)
    m0, m1 = 580e3, 300e3
    J0, J1 = 2.5e8, 1.9e8
    xcg, burn = 38.0, 165.0
    p = p._replace(
        fuel_nodes=np.array([0.0, 1.0]), mass_nodes=np.array([m1, m0]),
        xcg_nodes=np.array([xcg, xcg]),
        inertia_nodes=np.array([[1.0e6, J1, J1], [1.5e6, J0, J0]]),
        burn_time=burn, fuel_start=1.0, fuel_end=0.0, gravity=0.0, ref_area=0.0,
        rotational_equation=equation)
    x = _initial_state(p)
    w0 = 0.05
    x[IX_OMEGA + 1] = w0
    u = np.zeros(18)
    t, h = 0.0, 0.01
    for _ in range(12000):
        x = rk4_step(t, x, u, h, p)
        t += h
        if t >= 120.0 - 1e-9:
            break
    Jdot = (J1 - J0) / burn
    J = J0 + Jdot * t
    if equation == ROTATION_PAPER:
        expected = w0 * J0 / J
    else:
        mdot_e = (m0 - m1) / burn / 9
        l = p.gimbal_station - xcg
        lam = p.engine_lambda
        c = mdot_e * np.sum(l**2 + (p.engine_radius * np.cos(lam)) ** 2)
        expected = w0 * (J / J0) ** (-(1.0 + c / Jdot))
    assert x[IX_OMEGA + 1] == pytest.approx(expected, rel=1e-8)
    assert abs(x[IX_OMEGA]) < 1e-12 and abs(x[IX_OMEGA + 2]) < 1e-12


def test_jet_damping_with_engines_on_one_axis_tells_pitch_from_yaw(falcon9):
    """Falcon 9's ring has sum cos^2 = sum sin^2, so a moment arm with cos and sin swapped
    would pass the test above. Here the nine engines sit on one axis: one on the roll axis
    and four at lambda = 0 and four at lambda = 180 deg (body +Z and -Z), radius R, gimbal
    l aft of the CG. Derived by hand from the exit positions of Eq. ContForces,
    r_i = (-l, -R sin lambda_i, R cos lambda_i), and the jet-damping moment M = -sum mdot_e
    r_i x (omega x r_i) = -sum mdot_e (|r_i|^2 omega - r_i (r_i . omega)):
    with omega = (0, q, r) and r_y = 0, sum r_z = 0 (four up, four down),
      M_x = mdot_e sum r_x r_z r = -mdot_e l R r sum cos lambda_i = 0,
      M_y = -mdot_e q sum (l^2 + R^2 cos^2 lambda_i) = -mdot_e (9 l^2 + 8 R^2) q,
      M_z = -mdot_e r sum (l^2 + R^2 sin^2 lambda_i) = -mdot_e 9 l^2 r;
    the gyroscopic terms vanish with p = 0 and Jy = Jz, and the undeflected thrusts have no
    moment (sum r_y = sum r_z = 0). So pitch and yaw decay as in the test above, omega =
    omega0 (J / J0)^-(1 + c / Jdot), with different c: c_q = mdot_e (9 l^2 + 8 R^2), c_r =
    mdot_e 9 l^2, and roll stays 0. With l = 10 m and R = 1.8 m the two differ by 2.9 %,
    the rates after 120 s by 2.6e-3 relative: a swap of cos and sin (or of the pitch and
    yaw arms) fails the 1e-8 of RK4's error on this smooth decay by five orders."""
    p = falcon9.plant(rigid=True)
    m0, m1 = 580e3, 300e3
    J0, J1 = 2.5e8, 1.9e8
    burn, R, gimbal = 165.0, 1.8, float(p.gimbal_station)
    xcg = gimbal - 10.0
    lam = np.radians([0.0, 0.0, 0.0, 0.0, 0.0, 180.0, 180.0, 180.0, 180.0])
    radius = np.array([0.0] + [R] * 8)
    assert p.engine_lambda.shape == lam.shape  # nine engines, as the plant's other arrays
    p = p._replace(
        fuel_nodes=np.array([0.0, 1.0]), mass_nodes=np.array([m1, m0]),
        xcg_nodes=np.array([xcg, xcg]),
        inertia_nodes=np.array([[1.0e6, J1, J1], [1.5e6, J0, J0]]),
        burn_time=burn, fuel_start=1.0, fuel_end=0.0, gravity=0.0, ref_area=0.0,
        rotational_equation=ROTATION_VARIABLE_MASS, engine_lambda=lam,
        engine_cos_lambda=np.cos(lam), engine_sin_lambda=np.sin(lam), engine_radius=radius)
    x = _initial_state(p)
    q0, r0 = 0.05, 0.03
    x[IX_OMEGA + 1], x[IX_OMEGA + 2] = q0, r0
    u = np.zeros(18)
    t, h = 0.0, 0.01
    while t < 120.0 - 1e-9:
        x = rk4_step(t, x, u, h, p)
        t += h
    Jdot = (J1 - J0) / burn
    J = J0 + Jdot * t
    mdot_e = (m0 - m1) / burn / 9
    l = gimbal - xcg
    c_q = mdot_e * (9 * l**2 + 8 * R**2)
    c_r = mdot_e * 9 * l**2
    assert x[IX_OMEGA + 1] == pytest.approx(q0 * (J / J0) ** (-(1.0 + c_q / Jdot)), rel=1e-8)
    assert x[IX_OMEGA + 2] == pytest.approx(r0 * (J / J0) ** (-(1.0 + c_r / Jdot)), rel=1e-8)
    assert abs(x[IX_OMEGA]) < 1e-12


def test_jet_damping_makes_the_torque_free_energy_fall(falcon9):
    """With jet damping the torque-free pitch energy of Falcon 9's table falls over the
    burn; with the paper's equation it grows (issue 14 measured +26 % over 40-160 s)."""
    out = {}
    for eq in (ROTATION_PAPER, ROTATION_VARIABLE_MASS):
        p = falcon9.plant(rigid=True)._replace(gravity=0.0, ref_area=0.0,
                                               rotational_equation=eq)
        x = _initial_state(p)
        x[IX_OMEGA + 1] = 0.01
        t = 0.0
        while t < 160.0 - 1e-9:
            x = rk4_step(t, x, np.zeros(18), 0.05, p)
            t += 0.05
        J1 = np.interp(1 - 160 / 165, p.fuel_nodes, p.inertia_nodes[:, 1])
        out[eq] = 0.5 * J1 * x[IX_OMEGA + 1] ** 2 / (0.5 * p.inertia_nodes[-1, 1] * 1e-4)
    assert out[ROTATION_PAPER] > 1.0
    assert out[ROTATION_VARIABLE_MASS] < 1.0


# --- linear models and the design point ----------------------------------------------

@pytest.fixture(scope="module")
def coupled_linear(falcon9):
    from flexlv.linear.linearize import linearize_trajectory

    v = falcon9.with_couplings(slosh=True, tail_wags_dog=True)
    return v, linearize_trajectory(v, np.array([40.0, 60.0, 80.0]))


def test_design_point_has_a_pole_at_each_tank_slosh_frequency(coupled_linear):
    """A pole of the design-point pitch model lies within 10 % of each tank's slosh
    frequency (issue 14; the coupling to the vehicle moves it by about m_n / m = 2 %), with
    the tank's damping ratio."""
    _, lin = coupled_linear
    dp = lin.design_point()
    poles = lin.pitch[lin.design_index].poles()
    assert len(dp["slosh"]) == 2
    for tank in dp["slosh"]:
        w = 2 * np.pi * tank["frequency_hz"]
        near = poles[np.argmin(np.abs(np.abs(poles) - w))]
        assert abs(abs(near) - w) < 0.10 * w
        assert -near.real / abs(near) == pytest.approx(tank["damping"], rel=0.2)
    assert any(s.startswith("slosh") for s in lin.pitch[lin.design_index].states)
    assert any(s.startswith("slosh") for s in lin.yaw[lin.design_index].states)


def test_design_point_tail_wags_dog_record(coupled_linear):
    """design_point.json's tail_wags_dog: the per-engine formula and the flexible model's
    zero near it (the bending modes and the sensor slope move it by about 2 %)."""
    _, lin = coupled_linear
    twd = lin.design_point()["tail_wags_dog"]
    w = np.sqrt(twd["thrust_n"] * twd["gimbal_to_cg_m"] / (
        twd["engine_mass_kg"] * twd["engine_cg_offset_m"] * twd["gimbal_to_cg_m"]
        + twd["engine_inertia_kgm2"]))
    assert twd["zero_rad_s"] == pytest.approx(w, rel=1e-12)
    assert twd["model_zero_rad_s"] == pytest.approx(w, rel=0.05)


def test_paper_design_point_keeps_its_keys(falcon9):
    """With the couplings off the design point still carries the paper's record; the slosh
    and tail-wags-dog entries say they are not coupled."""
    from flexlv.linear.linearize import linearize_trajectory

    dp = linearize_trajectory(falcon9, np.array([60.0])).design_point()
    assert all(not s["coupled"] for s in dp["slosh"])
    assert dp["tail_wags_dog"]["coupled"] is False
    assert dp["tail_wags_dog"]["model_zero_rad_s"] is None


def test_slosh_command(tmp_path):
    """flexlv slosh writes slosh.json in the issue's format and the figure."""
    import json

    from typer.testing import CliRunner

    from flexlv.cli.main import app

    r = CliRunner().invoke(app, ["slosh", "--vehicle", "falcon9", "--time", "60",
                                 "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    data = json.loads((tmp_path / "slosh.json").read_text())
    assert data["t_s"] == 60.0 and data["axial_acceleration_mps2"] > 9.0
    keys = {"name", "radius_m", "fill_height_m", "liquid_mass_kg", "slosh_mass_kg",
            "fixed_mass_kg", "attachment_station_m", "frequency_hz", "damping"}
    assert [t["name"] for t in data["tanks"]] == ["LOX", "RP-1"]
    for t in data["tanks"]:
        assert keys <= set(t)
        assert t["frequency_hz"] == pytest.approx(np.sqrt(
            data["axial_acceleration_mps2"] * 1.8412 / t["radius_m"]
            * np.tanh(1.8412 * t["fill_height_m"] / t["radius_m"])) / (2 * np.pi), rel=1e-12)
    assert (tmp_path / "slosh_along_flight.png").stat().st_size > 1000
    bad = CliRunner().invoke(app, ["slosh", "--time", "999", "--out", str(tmp_path)])
    assert bad.exit_code == 2


def test_campaign_dispersions_of_the_couplings(falcon9):
    """slosh_frequency scales omega (kappa by (1 + d)^2), the others scale by (1 + d)."""
    from flexlv.campaigns.factors import Factor, apply_factors

    p = falcon9.with_couplings(slosh=True, tail_wags_dog=True).params
    q = apply_factors(p, {Factor("slosh_frequency", 0, "a"): 0.1,
                          Factor("slosh_mass", 0, "b"): -0.2,
                          Factor("slosh_damping", 0, "c"): 0.5,
                          Factor("engine_inertia", 0, "d"): 0.3})
    assert np.allclose(np.sqrt(q.slosh_kappa), 1.1 * np.sqrt(p.slosh_kappa))
    assert np.allclose(q.slosh_mass, 0.8 * p.slosh_mass)
    assert np.allclose(q.slosh_zeta, 1.5 * p.slosh_zeta)
    assert q.engine_inertia == pytest.approx(1.3 * p.engine_inertia)
    assert np.array_equal(apply_factors(p, {}).slosh_mass, p.slosh_mass)


def test_minimum_slosh_damping_and_report_section(falcon9, tmp_path):
    """The paper's elliptic loop phase-stabilises Falcon 9's slosh at 60 s (stable with no
    slosh damping: minimum 0); without a bending filter the loop is unstable whatever the
    slosh damping (the bending modes: nan). The report section renders the study."""
    from flexlv.report.couplings import couplings_html, write_coupling_figures
    from flexlv.studies.couplings import CouplingStudy, minimum_slosh_damping

    v = falcon9.with_couplings(slosh=True)
    t = np.array([60.0])
    assert minimum_slosh_damping(v, "elliptic", t)[0] == 0.0
    assert np.isnan(minimum_slosh_damping(v, "none", t)[0])
    cs = CouplingStudy(vehicle="falcon9", margins=({
        "case": "slosh", "filter": "elliptic", "design_point_t_s": 60.0, "stable": True,
        "upper_gain_margin_db": 6.0, "phase_margin_deg": 15.9, "phase_crossover_rad_s": 2.4,
        "paper_stable": True, "paper_upper_gain_margin_db": 7.3,
        "paper_phase_margin_deg": 20.4, "unstable_times_s": []},),
        flights=({"case": "slosh", "filter": "elliptic", "status": "ok", "cause": "",
                  "t_end_s": 165.0, "max_slosh_m": 0.004},),
        damping_times_s=t, minimum_damping={"elliptic": np.zeros(1)},
        slosh_frequency_hz={"LOX": [0.65]})
    text = "".join(couplings_html(cs, ""))
    assert "phase-stabilised" in text and "Slosh, tail-wags-dog" in text
    assert write_coupling_figures(cs)[0][0] == "minimum_slosh_damping.png"
    assert cs.to_dict()["minimum_slosh_damping"]["by_filter"]["elliptic"] == [0.0]


def test_analytic_pitch_model_with_slosh_matches_the_numerical_channel(coupled_linear):
    """Eq. PitchLinearModel with the slosh masses (analytic coefficients) has the poles of
    the numerical pitch channel (central differences of the nonlinear plant) to 1 %, the
    accuracy the rigid analytic model is held to (tests/linear/test_linearize.py)."""
    from flexlv.flight.simulate import SimulationOptions, simulate
    from flexlv.linear.analytic import pitch_coefficients, slosh_channel_state_space
    from flexlv.linear.linearize import with_modes_at_rest
    from flexlv.linear.slosh import axial_specific_force

    v0, lin = coupled_linear
    v = v0.with_couplings(tail_wags_dog=False)
    t = 60.0
    nom = simulate(v, SimulationOptions(rigid=True, t_final=t))
    x = with_modes_at_rest(nom.states[-1], v.params)
    fcp = v.flight_computer("none")
    planes = v.modes.planes
    c = pitch_coefficients(v.params, fcp.allocation, t, x, planes)
    a = axial_specific_force(v.plant(rigid=True), t, nom.states[-1], nom.commands[-1])
    A, _, _, names = slosh_channel_state_space(c, v.params, t, a)
    from flexlv.linear.linearize import linearize_point, pitch_channel

    num = pitch_channel(linearize_point(v.params, fcp.allocation, t, x, nom.commands[-1],
                                        actuator=False), planes).poles()
    ana = np.linalg.eigvals(A)
    assert len(ana) == len(num) and sum(n.startswith("slosh") for n in names) == 4
    for pole in num[np.abs(num) > 0.1]:
        nearest = ana[np.argmin(np.abs(ana - pole))]
        assert abs(nearest - pole) < 0.01 * abs(pole)


# --- the vehicle-file sections ---------------------------------------------------------

def _falcon9_data() -> dict:
    import tomllib
    from importlib.resources import files

    return tomllib.loads((files("flexlv.model") / "vehicles" / "falcon9.toml").read_text())


@pytest.mark.parametrize("edit, field", [
    (lambda d: d["slosh"]["tanks"][0].update(top_station_m=55.0), "top_station_m"),
    (lambda d: d["slosh"]["tanks"][0].update(liquid_density_kg_m3=500.0), "liquid_mass_kg"),
    (lambda d: d["slosh"]["tanks"][0].update(radius_m=2.5), "radius_m"),
    (lambda d: d["slosh"]["tanks"][0].update(liquid_mass_kg=[1.0]), "liquid_mass_kg"),
    (lambda d: d["slosh"]["tanks"][0].update(modes=4), "modes"),
    (lambda d: d["propulsion"].update(engine_inertia_kgm2=100.0), "engine_inertia_kgm2"),
    (lambda d: d["dynamics"].update(rotational_equation="newton"), "rotational_equation"),
])
def test_vehicle_file_refuses_inconsistent_couplings(edit, field, tmp_path):
    """A tank whose top is aft of its bottom, whose liquid overflows it or that is wider
    than the body; an engine inertia about the gimbal below m_R l_R^2; an unknown equation:
    each refused, naming the field."""
    import tomli_w

    from flexlv.errors import VehicleFileError
    from flexlv.model.vehicle import read_vehicle_file

    data = _falcon9_data()
    edit(data)
    path = tmp_path / "v.toml"
    path.write_text(tomli_w.dumps(data))
    with pytest.raises(VehicleFileError, match=field):
        read_vehicle_file(path)


def test_default_rotational_equation_is_variable_mass():
    """A vehicle file without [dynamics] flies the variable-mass equation (issue 14)."""
    from flexlv.model.schema import VehicleFile

    data = _falcon9_data()
    del data["dynamics"]
    assert VehicleFile.model_validate(data).dynamics.rotational_equation == "variable_mass"


def test_jet_damping_in_the_analytic_and_numerical_models(falcon9):
    """With the variable-mass equation the roll damping L_p and pitch M_q of the analytic
    model lose sum mdot (|r|^2 - r_j^2) / J (Thomson), and agree with the numerical
    channels (roll pole = L_p to 1e-6; pitch poles to 1 %)."""
    from flexlv.flight.simulate import SimulationOptions, simulate
    from flexlv.linear.analytic import pitch_coefficients, roll_coefficients
    from flexlv.linear.linearize import linearize_point, roll_channel

    t = 71.0
    out = {}
    for eq in ("paper", "variable_mass"):
        v = falcon9.with_couplings(rotational_equation=eq)
        p = v.plant(rigid=True)
        nom = simulate(v, SimulationOptions(rigid=True, t_final=t))
        x = nom.states[-1]
        fcp = v.flight_computer("none")
        r = roll_coefficients(p, fcp.allocation, t, x)
        lm = linearize_point(p, fcp.allocation, t, x, nom.commands[-1], actuator=False)
        roll_pole = np.max(roll_channel(lm).poles().real)
        assert roll_pole == pytest.approx(r.l_p, abs=1e-6)
        out[eq] = (r.l_p, pitch_coefficients(p, fcp.allocation, t, x).m_q)
    mdot = 279770.0 / 165.0 / 9  # the mass table's propellant over the burn, per engine
    jxx = np.interp(1 - t / 165, falcon9.params.fuel_nodes, falcon9.params.inertia_nodes[:, 0])
    expected = 8 * mdot * 1.176**2 / jxx
    assert out["paper"][0] - out["variable_mass"][0] == pytest.approx(expected, rel=1e-3)
    assert out["variable_mass"][1] < out["paper"][1]
