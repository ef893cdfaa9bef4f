"""Control design: the paper's controller and filters on the paper's and flexlv's design-point
models, the closed loops, the discrete flight-computer law, and the filtered nonlinear
flights.

References: the paper (arXiv 2309.13032), section Control Design: Eq. TFflex, G_N(s), G_E(s),
K_P = -114.5916, K_PI(s) = -214.2862 (1 + 0.1/s); "the notch filter provides better gain
and phase margins as compared to the elliptic filter". The check in
docs/references.md ("Checks on the paper's numbers") closed the loop on the paper's TFs
with the architecture
delta = F [K_PI (theta_ref - theta_m) - K_P q_m]: no filter -> unstable; notch -> GM about
8.9 dB, PM about 43 deg; elliptic -> GM about 7.6 dB, PM about 20 deg.
"""

from __future__ import annotations

import json
import math

import control
import numpy as np
import pytest

from flexlv.control.loop_analysis import analyze, analyze_loops
from flexlv.control.loops import (
    LoopElements,
    closed_loop,
    digital_feedback_gains,
    digital_filter,
    flight_loop_elements,
    open_loop,
    pade_loop_elements,
    paper_pitch_controller,
    vehicle_pitch_controller,
)
from flexlv.control.margins import loop_margins
from flexlv.core.flight_computer import flight_computer_state_size, flight_computer_step
from flexlv.core.rotations import quat_multiply
from flexlv.flight.simulate import SimulationOptions, simulate
from flexlv.linear.linearize import (
    PAPER_TFFLEX_DEN,
    PAPER_TFFLEX_NUM,
    LinearModel,
    linearize_trajectory,
)
from flexlv.model.build import flight_computer_params
from flexlv.model.filters import flight_computer_sos
from flexlv.model.prepared import prepare_vehicle
from flexlv.model.vehicle import load_vehicle

R2D = 180.0 / np.pi


def paper_flexible_model() -> LinearModel:
    """Eq. TFflex as a channel model (rad/rad): outputs measured attitude, true attitude
    (the paper gives only one) and measured rate (s times the attitude)."""
    ss = control.ss(control.tf(np.array(PAPER_TFFLEX_NUM) * R2D, PAPER_TFFLEX_DEN))
    C = np.vstack([ss.C, ss.C, ss.C @ ss.A])
    D = np.vstack([ss.D, ss.D, ss.C @ ss.B])
    return LinearModel(t=71.0, A=ss.A, B=ss.B, C=C, D=D,
                       states=tuple(f"x{i}" for i in range(ss.nstates)), inputs=("d",),
                       outputs=("meas", "true", "rate"))


def upper_margin(m) -> float:
    """The high-frequency (rigid-body) gain margin: the smallest positive one [dB]."""
    return min(g.db for g in m.gain_margins if g.db > 0.0)


@pytest.fixture(scope="module")
def falcon9_linear():
    return linearize_trajectory("falcon9")


def test_paper_model_with_paper_controller_reproduces_the_reference_margins() -> None:
    model = paper_flexible_model()
    m = {f: loop_margins(open_loop(model, paper_pitch_controller(f)))
         for f in ("none", "notch", "elliptic")}
    assert not m["none"].closed_loop_stable  # the paper: unfiltered peaks destabilise
    assert m["notch"].closed_loop_stable and m["elliptic"].closed_loop_stable
    # reference note: notch GM ~8.9 dB / PM ~43 deg, elliptic GM ~7.6 dB / PM ~20 deg
    # (quoted to 0.1 dB and 1 deg: tolerances 0.1 dB and 1 deg)
    assert upper_margin(m["notch"]) == pytest.approx(8.9, abs=0.1)
    assert m["notch"].phase_margin_deg == pytest.approx(43.0, abs=1.0)
    assert upper_margin(m["elliptic"]) == pytest.approx(7.6, abs=0.1)
    assert m["elliptic"].phase_margin_deg == pytest.approx(20.0, abs=1.0)


def _grid_margins(L: control.StateSpace, w_max: float = 1e3, n: int = 120001
                  ) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
    """Gain margins [(dB, rad/s)] and phase margins [(deg, rad/s)] of a SISO loop from its
    own frequency response on a log grid (1e-3 .. w_max rad/s, 5e-5 decade spacing),
    written independently of flexlv.control.margins: L(jw) (or L(e^{jw dt})) by a linear
    solve per frequency, crossings by sign change and linear interpolation."""
    dt = L.dt if L.isdtime(strict=True) else None
    top = min(w_max, 0.999 * np.pi / dt) if dt else w_max
    w = np.logspace(-3, np.log10(top), n)
    s = np.exp(1j * w * dt) if dt else 1j * w
    A, B, C = np.asarray(L.A), np.asarray(L.B), np.asarray(L.C)
    eye = np.eye(A.shape[0])
    h = np.empty(s.shape, complex)
    for k in range(0, s.size, 4000):  # C (sI - A)^-1 B + D, one solve per frequency
        chunk = s[k:k + 4000]
        x = np.linalg.solve(chunk[:, None, None] * eye - A, np.broadcast_to(
            B, (chunk.size, *B.shape)))
        h[k:k + 4000] = (C @ x)[:, 0, 0] + L.D[0, 0]
    gms, pms = [], []
    for i in np.flatnonzero(np.sign(h.imag[:-1]) != np.sign(h.imag[1:])):
        f = h.imag[i] / (h.imag[i] - h.imag[i + 1])
        hr = h.real[i] + f * (h.real[i + 1] - h.real[i])
        if hr < 0.0:
            gms.append((-20 * np.log10(-hr), w[i] + f * (w[i + 1] - w[i])))
    mag = np.abs(h) - 1.0
    for i in np.flatnonzero(np.sign(mag[:-1]) != np.sign(mag[1:])):
        f = mag[i] / (mag[i] - mag[i + 1])
        ph = np.angle(h[i] + f * (h[i + 1] - h[i]), deg=True)
        pms.append(((ph + 180.0) % 360.0, w[i] + f * (w[i + 1] - w[i])))
    return gms, pms


@pytest.mark.parametrize("loop", ["paper TFflex", "flexlv design point", "flight loop"])
def test_margins_agree_with_python_control_and_an_independent_grid(falcon9_linear, loop
                                                                   ) -> None:
    """Library oracle and in-test oracle for the margins the tables report: the same loop
    (notch and elliptic) through ``control.stability_margins(returnall=True)`` (python-
    control 0.10: crossings from the polynomial's roots) and through this test's own
    frequency grid. Continuous loops on the paper's TFflex and on flexlv's design-point
    model, and the discrete flight loop (servo, hold, 100 Hz; python-control on its
    frequency response, 20001 points, as its polynomial method is continuous-only, and
    its default grid finds spurious low-frequency crossings). Tolerances: 0.01 dB and
    0.05 deg and 0.1 % in frequency, from the grid's spacing (5e-5 decade, 1.2e-4 in
    frequency: the interpolation error in |L| at a crossing is below 1e-3 dB); python-control's own
    root-finding is exact to 1e-6 on these. python-control also reports crossings
    that are not margins: far above the loop's bandwidth from round-off of the high-order
    polynomial (305 dB at 4.6e7 rad/s on the elliptic loop) and at G_E's transmission zero
    (256 dB at 27.58 rad/s), so its list is cut at 1e3 rad/s and 100 dB."""
    vf = load_vehicle("falcon9")
    model = (paper_flexible_model() if loop == "paper TFflex"
             else falcon9_linear.pitch[falcon9_linear.design_index])
    elements = flight_loop_elements(vf) if loop == "flight loop" else LoopElements()
    for name in ("notch", "elliptic"):
        ctrl = (paper_pitch_controller(name) if loop == "paper TFflex"
                else vehicle_pitch_controller(vf, name, falcon9_linear.design_time))
        L = open_loop(model, ctrl, elements)
        m = loop_margins(L)
        mine = sorted((g.db, g.rad_s) for g in m.gain_margins)
        grid_gm, grid_pm = _grid_margins(L)
        if L.isdtime(strict=True):  # python-control's 'poly' method is continuous-only
            w = np.logspace(-3, np.log10(0.999 * np.pi / L.dt), 20001)
            gm, pm, _, wpc, wgc, _ = control.stability_margins(control.frd(L, w),
                                                               returnall=True)
        else:
            gm, pm, _, wpc, wgc, _ = control.stability_margins(L, returnall=True)
        # a "margin" above 100 dB is a transmission zero on the axis (G_E's s^2 + 760.8)
        keep = (np.asarray(wpc) < 1e3) & (np.abs(20 * np.log10(np.asarray(gm))) < 100.0)
        ctl = sorted(zip(20 * np.log10(np.asarray(gm)[keep]), np.asarray(wpc)[keep],
                         strict=True))
        assert len(mine) == len(ctl) == len(grid_gm), (name, mine, ctl, grid_gm)
        for (a_db, a_w), (b_db, b_w), (c_db, c_w) in zip(mine, ctl, sorted(grid_gm),
                                                         strict=True):
            assert a_db == pytest.approx(b_db, abs=0.01) and a_db == pytest.approx(c_db,
                                                                                  abs=0.01)
            assert a_w == pytest.approx(b_w, rel=1e-3) and a_w == pytest.approx(c_w, rel=1e-3)
        pm_ctl = min(np.asarray(pm)[np.asarray(wgc) < 1e3])
        pm_grid = min(p for p, _ in grid_pm)
        assert m.phase_margin_deg == pytest.approx(pm_ctl, abs=0.05)
        assert m.phase_margin_deg == pytest.approx(pm_grid, abs=0.05)


def test_falcon9_design_point_loops_reproduce_the_paper_finding(falcon9_linear) -> None:
    # issue "Done when": unfiltered flexible loop unstable; notch and elliptic stable; the
    # notch has the larger gain and phase margins. flexlv's own design-point model must also
    # give margins close to those on the paper's Eq. TFflex (the TFs agree to ~1 %):
    # within 0.5 dB and 2 deg.
    vf = load_vehicle("falcon9")
    res = {f: analyze_loops(falcon9_linear, vehicle_pitch_controller(vf, f))
           for f in ("none", "notch", "elliptic")}
    assert res["none"].rigid.closed_loop_stable  # the rigid loop is fine without filter
    assert not res["none"].flexible.closed_loop_stable
    assert res["notch"].flexible.closed_loop_stable
    assert res["elliptic"].flexible.closed_loop_stable
    n, e = res["notch"].flexible, res["elliptic"].flexible
    assert upper_margin(n) > upper_margin(e)
    assert n.phase_margin_deg > e.phase_margin_deg
    paper = paper_flexible_model()
    for f in ("notch", "elliptic"):
        ref = loop_margins(open_loop(paper, paper_pitch_controller(f)))
        assert upper_margin(res[f].flexible) == pytest.approx(upper_margin(ref), abs=0.5)
        assert res[f].flexible.phase_margin_deg == pytest.approx(ref.phase_margin_deg, abs=2.0)
    # both filters gain-stabilise both pitch bending modes (peaks below 0 dB); the
    # unfiltered loop has both above 0 dB
    assert all(p < 0.0 for p in res["notch"].bending_peaks_db)
    assert all(p < 0.0 for p in res["elliptic"].bending_peaks_db)
    assert all(p > 0.0 for p in res["none"].bending_peaks_db)
    record = res["elliptic"].margins_record()
    for key in ("filter", "design_point_t_s", "rigid_closed_loop_stable",
                "flexible_closed_loop_stable", "gain_margins_db", "phase_margin_deg",
                "phase_crossover_rad_s", "bending_peaks_db", "along_trajectory"):
        assert key in record
    assert len(record["along_trajectory"]) == len(falcon9_linear.times)
    assert all(p["closed_loop_stable"] for p in record["along_trajectory"])


def test_closed_loop_poles_are_the_zeros_of_the_return_difference(falcon9_linear) -> None:
    # two constructions of the same loop: poles of theta/theta_ref (feedback algebra in
    # closed_loop) and of feedback(L, 1) (margins) must coincide; the filter, the PI
    # integrator, the actuator and the Pade hold included.
    model = falcon9_linear.pitch[falcon9_linear.design_index]
    ctrl = paper_pitch_controller("notch")
    el = LoopElements(actuator_wn_rad_s=50.0, actuator_zeta=0.7, delay_s=0.005)
    p_cl = np.sort_complex(control.poles(closed_loop(model, ctrl, el)))
    p_m = np.sort_complex(np.asarray(loop_margins(open_loop(model, ctrl, el)).closed_loop_poles))
    assert p_cl.shape == p_m.shape
    np.testing.assert_allclose(p_cl, p_m, rtol=1e-6, atol=1e-8)
    # unit step: zero steady-state error (PI on the attitude)
    y = control.step_response(closed_loop(model, ctrl, el), np.linspace(0, 60, 3001)).outputs
    assert np.ravel(y)[-1] == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize("name", ["notch", "elliptic"])
@pytest.mark.parametrize("w", [0.5, 3.0, 10.0])
def test_flight_computer_law_is_the_analysed_controller(name, w) -> None:
    # The compiled flight computer (Tustin integral, prewarped SOS filter at 100 Hz) driven by
    # a small pitch oscillation theta_m = a sin(w t), q_m = a w cos(w t) about a fixed
    # reference (vertical phase) must reproduce the continuous controller of the analysis,
    # delta_E = -F(jw) [K_PI(jw) + K_rate jw] theta_m, to 1 % in gain and 1 deg in phase at
    # w dt <= 0.1 (Tustin's warping of the integrator is below 0.1 % there).
    vf = load_vehicle("falcon9")
    ctrl = vehicle_pitch_controller(vf, name)
    fcp = flight_computer_params(vf, flight_computer_sos(ctrl.bending_filter,
                                                         1.0 / vf.control.flight_computer_rate_hz))
    from flexlv.core.flight_computer import guidance_quaternion

    q_ref = guidance_quaternion(1.0, fcp)
    a = 1e-4
    n = int(round(60.0 / fcp.dt))
    t = np.arange(n) * fcp.dt
    z = np.zeros(flight_computer_state_size(fcp))
    out = np.empty(n)
    for k in range(n):
        th = a * np.sin(w * t[k])
        dq = np.array([np.cos(th / 2), 0.0, np.sin(th / 2), 0.0])  # body-y rotation
        _, v, z, _ = flight_computer_step(1.0, quat_multiply(q_ref, dq),
                                          np.array([0.0, a * w * np.cos(w * t[k]), 0.0]),
                                          z, fcp)
        out[k] = v[1]
    keep = t > 40.0  # transients of the filter and the integrator have decayed
    # the integral of a sine started at 0 keeps a constant offset: fit it too
    basis = np.column_stack([np.sin(w * t[keep]), np.cos(w * t[keep]), np.ones(keep.sum())])
    cs, cc, _ = np.linalg.lstsq(basis, out[keep], rcond=None)[0]
    measured = complex(cs, cc) / a  # output phasor per unit input phasor (sin -> 1)
    s = 1j * w
    F = ctrl.bending_filter.frequency_response([w])[0]
    expected = -F * (ctrl.k_att * (1 + ctrl.k_int / s) + ctrl.k_rate * s)
    assert abs(measured) == pytest.approx(abs(expected), rel=0.01)
    assert np.degrees(np.angle(measured / expected)) == pytest.approx(0.0, abs=1.0)


@pytest.mark.parametrize("name", ["notch", "elliptic"])
def test_filtered_nonlinear_flights_reach_staging(name) -> None:
    # issue "Done when": with either filter the flexible flight with the paper's wind (10 kt
    # north and east, in the vehicle file) ends ok at 165 s with every attitude error below
    # 0.5 deg after t = 10 s (the paper: "within a fraction of a degree").
    res = simulate("falcon9", SimulationOptions(bending_filter=name))
    assert res.status == "ok" and res.t_end == pytest.approx(165.0)
    assert res.n_modes == 4
    err = res.summary(check_after_s=10.0)["max_abs_attitude_error_deg"]
    assert max(err.values()) < 0.5


def test_scheduled_gains_are_flown_and_analysed_as_scheduled() -> None:
    # titan2 schedules its pitch gains on time ([control.pitch_yaw] schedule_time_s): the
    # flight computer and the loop analysis interpolate the same table linearly in time
    vf = load_vehicle("titan2")
    c = vf.control.pitch_yaw
    fcp = prepare_vehicle("titan2").flight_computer("none")
    np.testing.assert_allclose(fcp.gain_times, c.schedule_time_s)
    mid = 0.5 * (c.schedule_time_s[2] + c.schedule_time_s[3])
    expected = 0.5 * (c.attitude_gain_deg_per_rad[2] + c.attitude_gain_deg_per_rad[3]) / R2D
    assert vehicle_pitch_controller(vf, "elliptic", mid).k_att == pytest.approx(expected)
    assert vehicle_pitch_controller(vf, "elliptic", 500.0).k_rate == pytest.approx(
        c.rate_gain_deg_per_rad_s[-1] / R2D)  # held beyond the last node
    # with the schedule the elliptic loop is stable at every time of the flight
    from flexlv.control.loop_analysis import analyze

    res = analyze(vf, "elliptic", linearization=linearize_trajectory(
        "titan2", times=np.arange(5.0, 156.0, 10.0)))
    assert all(p.closed_loop_stable for p in res.along_trajectory)


def test_a_list_of_gains_needs_a_schedule(tmp_path) -> None:
    import tomllib

    from flexlv.errors import VehicleFileError
    from flexlv.model.vehicle import parse_vehicle, resolve_vehicle_path

    data = tomllib.loads(resolve_vehicle_path("falcon9").read_text())
    data["control"]["pitch_yaw"]["attitude_gain_deg_per_rad"] = [-200.0, -100.0]
    with pytest.raises(VehicleFileError, match="schedule_time_s"):
        parse_vehicle(data, "test")
    data["control"]["pitch_yaw"]["schedule_time_s"] = [0.0, 100.0, 165.0]
    with pytest.raises(VehicleFileError, match="2 values for 3 schedule times"):
        parse_vehicle(data, "test")


# --------------------------------------------------------------------------------------
# The loop judged as it flies (issue 12 item 3)
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def falcon9_analyses(falcon9_linear):
    vf = load_vehicle("falcon9")
    return {f: analyze(vf, f, linearization=falcon9_linear) for f in ("notch", "elliptic")}


# regression: the flight loop's 38.1 / 15.8 deg are flexlv's recorded values (49dd4ff)
@pytest.mark.regression
def test_margins_json_has_the_flight_loop_on_top_and_the_paper_convention_beside(
        falcon9_analyses, falcon9_linear) -> None:
    rec = {f: a.margins_record() for f, a in falcon9_analyses.items()}
    for f, r in rec.items():
        paper = r["paper_convention"]
        assert r["convention"] == "flight" and paper["convention"] == "paper"
        assert set(paper) == set(r) - {"paper_convention", "pitch", "yaw", "roll",
                                       "actuator_loops", "conventions"}
        assert r["loop_elements"]["sample_time_s"] == pytest.approx(0.01)
        assert r["loop_elements"]["actuator_wn_rad_s"] is not None
        assert paper["loop_elements"]["actuator_wn_rad_s"] is None
        assert r["flexible_closed_loop_stable"] and paper["flexible_closed_loop_stable"]
        # the flight loop is judged along the whole trajectory
        assert len(r["along_trajectory"]) == len(falcon9_linear.times)
        assert all(p["closed_loop_stable"] for p in r["along_trajectory"])
        assert falcon9_analyses[f].paper.convention == "paper"
    # the paper's convention keeps the paper's margins (8.92 dB / 42.6 deg notch,
    # 7.59 dB / 20.4 deg elliptic)
    pn, pe = rec["notch"]["paper_convention"], rec["elliptic"]["paper_convention"]
    assert pn["upper_gain_margin_db"] == pytest.approx(8.92, abs=0.01)
    assert pn["phase_margin_deg"] == pytest.approx(42.6, abs=0.1)
    assert pe["upper_gain_margin_db"] == pytest.approx(7.59, abs=0.01)
    assert pe["phase_margin_deg"] == pytest.approx(20.4, abs=0.1)
    # servo and hold cost phase (measured: notch 9.14 dB / 38.1 deg, elliptic 6.58 dB /
    # 15.8 deg); the notch keeps the larger margins
    n, e = rec["notch"], rec["elliptic"]
    assert n["phase_margin_deg"] > e["phase_margin_deg"]
    assert n["upper_gain_margin_db"] > e["upper_gain_margin_db"]
    assert n["phase_margin_deg"] == pytest.approx(38.1, abs=0.5)
    assert e["phase_margin_deg"] == pytest.approx(15.8, abs=0.5)
    assert n["phase_margin_deg"] < pn["phase_margin_deg"]
    assert e["phase_margin_deg"] < pe["phase_margin_deg"]
    json.dumps(rec, allow_nan=False)


@pytest.mark.parametrize("name", ["notch", "elliptic"])
def test_discrete_flight_loop_agrees_with_the_pade_loop(falcon9_linear, name) -> None:
    # The chosen discrete loop (ZOH plant and servo, Tustin law and filter sections) against
    # the alternative: the continuous loop with the servo, a first-order Pade of half a
    # period and the continuous filter. At Falcon 9's design point both are stable with
    # margins within 0.2 dB and 1 deg.
    vf = load_vehicle("falcon9")
    model = falcon9_linear.pitch[falcon9_linear.design_index]
    ctrl = vehicle_pitch_controller(vf, name)
    md = loop_margins(open_loop(model, ctrl, flight_loop_elements(vf)))
    mp = loop_margins(open_loop(model, ctrl, pade_loop_elements(vf)))
    assert md.closed_loop_stable and mp.closed_loop_stable
    assert md.upper_gain_margin_db == pytest.approx(mp.upper_gain_margin_db, abs=0.2)
    assert md.lower_gain_margin_db == pytest.approx(mp.lower_gain_margin_db, abs=0.2)
    assert md.phase_margin_deg == pytest.approx(mp.phase_margin_deg, abs=1.0)


def test_discrete_closed_loop_poles_are_the_zeros_of_the_return_difference(falcon9_linear
                                                                          ) -> None:
    vf = load_vehicle("falcon9")
    model = falcon9_linear.pitch[falcon9_linear.design_index]
    ctrl = vehicle_pitch_controller(vf, "notch")
    for el in (flight_loop_elements(vf), flight_loop_elements(vf, computation_delay_s=0.004)):
        cl = closed_loop(model, ctrl, el)
        assert cl.dt == pytest.approx(0.01)
        p_cl = np.sort_complex(control.poles(cl))
        p_m = np.sort_complex(np.asarray(loop_margins(open_loop(model, ctrl, el))
                                         .closed_loop_poles))
        np.testing.assert_allclose(p_cl, p_m, rtol=1e-6, atol=1e-8)
        y = control.step_response(cl, np.arange(0.0, 60.0, 0.01)).outputs
        assert np.ravel(y)[-1] == pytest.approx(1.0, abs=0.01)
    # a computation delay costs phase
    m0 = loop_margins(open_loop(model, ctrl, flight_loop_elements(vf)))
    m4 = loop_margins(open_loop(model, ctrl, flight_loop_elements(vf, 0.004)))
    assert m4.phase_margin_deg < m0.phase_margin_deg


@pytest.mark.parametrize("name", ["notch", "elliptic"])
def test_analysed_discrete_law_is_the_flight_computer_law_sample_by_sample(name) -> None:
    # The discrete controller of the flight loop (Tustin integral, rate gain, the
    # filter's Tustin sections) must equal the compiled flight computer sample by
    # sample: v_E = -F(z) [K_PI(z) theta_m + K_rate q_m] (reference held).
    from flexlv.core.flight_computer import guidance_quaternion

    vf = load_vehicle("falcon9")
    ctrl = vehicle_pitch_controller(vf, name)
    dt = 1.0 / vf.control.flight_computer_rate_hz
    fcp = flight_computer_params(vf, filter_sos=flight_computer_sos(ctrl.bending_filter, dt))
    q_ref = guidance_quaternion(1.0, fcp)
    rng = np.random.default_rng(3)
    n = 400
    th = 1e-6 * rng.standard_normal(n)
    q = 1e-5 * rng.standard_normal(n)
    z = np.zeros(flight_computer_state_size(fcp))
    out = np.empty(n)
    for k in range(n):
        dq = np.array([np.cos(th[k] / 2), 0.0, np.sin(th[k] / 2), 0.0])
        _, v, z, _ = flight_computer_step(1.0, quat_multiply(q_ref, dq),
                                          np.array([0.0, q[k], 0.0]), z, fcp)
        out[k] = v[1]
    law = control.series(digital_feedback_gains(ctrl, dt),
                         digital_filter(ctrl.bending_filter, dt))
    ref = -np.ravel(control.forced_response(law, np.arange(n) * dt, np.vstack([th, q])).outputs)
    np.testing.assert_allclose(out, ref, rtol=1e-6, atol=1e-9 * np.abs(ref).max())


# --------------------------------------------------------------------------------------
# The whole loop: pitch, yaw and roll, disk margins, each engine's loop (issue 17)
# --------------------------------------------------------------------------------------


def test_margins_json_has_the_three_axes_and_pitch_and_yaw_agree(falcon9_analyses) -> None:
    """Falcon 9 is axisymmetric (nine engines, modes in both planes alike): its yaw loop
    is its pitch loop. Measured at the design point (flight loop, elliptic): gain increase
    6.58 / 6.58 dB, phase 15.9 / 15.9 deg, disk margin 0.2779 / 0.2780. The gain
    *reduction* margin (the low-frequency aerodynamic one) differs by 0.18 dB (17.17 vs
    17.35): the vehicle flies at 4.35 deg of incidence in the pitch plane, where a
    perturbation in that plane sees the tangent slope C_N'(alpha) of the cross-flow term
    and one across it the secant C_N / alpha (docs/decisions.md #51); so 0.1 dB / 0.1 deg
    on the increase, phase and disk margins, 0.3 dB on the reduction margin. Roll (no
    bending filter, its own gains) is stable with margins on both sides."""
    for la in falcon9_analyses.values():
        rec = la.margins_record()
        assert {"pitch", "yaw", "roll", "conventions"} <= set(rec)
        assert rec["pitch"]["axis"] == "pitch" and rec["yaw"]["axis"] == "yaw"
        # the top level stays the pitch block (compatibility)
        assert rec["upper_gain_margin_db"] == rec["pitch"]["upper_gain_margin_db"]
        for conv in (lambda r: r, lambda r: r["paper_convention"]):
            p, y = conv(rec["pitch"]), conv(rec["yaw"])
            assert p["gain_increase_margin_db"] == pytest.approx(
                y["gain_increase_margin_db"], abs=0.1)
            assert p["phase_margin_abs_deg"] == pytest.approx(y["phase_margin_abs_deg"],
                                                              abs=0.1)
            assert p["gain_reduction_margin_db"] == pytest.approx(
                y["gain_reduction_margin_db"], abs=0.3)
        assert rec["pitch"]["disk_margin"]["alpha"] == pytest.approx(
            rec["yaw"]["disk_margin"]["alpha"], rel=0.01)
        roll = rec["roll"]
        assert roll["filter"]["name"] == "none" and roll["flexible_closed_loop_stable"]
        assert all(p["closed_loop_stable"] for p in roll["along_trajectory"])
        assert roll["gain_increase_margin_db"] > 6.0 and roll["gain_reduction_margin_db"] > 6.0
        assert roll["phase_margin_abs_deg"] > 30.0 and roll["phase_margin_direction"] == "lag"
        assert 0.0 < roll["disk_margin"]["alpha"] < math.inf
        # readable: positive numbers with a direction, the crossover they belong to
        for block in (rec["pitch"], rec["yaw"], roll):
            assert block["gain_increase_margin_db"] > 0 and block["gain_reduction_margin_db"] > 0
            assert block["phase_margin_abs_deg"] > 0
            assert block["phase_margin_crossover_rad_s"] > 0
        json.dumps(rec, allow_nan=False)


def test_loop_broken_at_each_engine(falcon9_analyses) -> None:
    """Nine engines, two gimbal axes each: 18 loops, each broken at one gimbal command with
    the other 17 and the three channels closed. A check with a known answer: the engine
    carries 1/9 of a channel's authority, so raising its gain by k raises the channel's
    loop by (1 + (k - 1)/9): the channel's 6.58-dB increase margin (elliptic, flight loop)
    is reached at k = 1 + 9 (10^(6.58/20) - 1) = 11.2, i.e. 20.98 dB; and an engine's
    gain may fall to 0 (the channel loses 1/9, -1.02 dB, well inside its 17-dB reduction
    margin): no reduction margin, no gain crossover (|L_j| < 1)."""
    la = falcon9_analyses["elliptic"]
    loops = la.actuator_loops
    assert len(loops) == 18 and {a.engine for a in loops} == set(range(1, 10))
    assert all(a.margins.closed_loop_stable for a in loops)
    inc = readable_margins_of(la.flexible)["gain_increase_margin_db"]
    expected = 20 * math.log10(1 + 9 * (10 ** (inc / 20) - 1))
    centre = [a for a in loops if readable_margins_of(a.margins)["gain_increase_margin_db"]
              < 30.0]
    assert centre, "no engine loop limited by the rigid-body crossover"
    for a in centre:
        r = readable_margins_of(a.margins)
        assert r["gain_increase_margin_db"] == pytest.approx(expected, abs=0.3)
        assert r["gain_reduction_margin_db"] is None
    rec = la.margins_record()["actuator_loops"]
    assert len(rec) == 18 and rec[0]["input"] == "mu0_rad"


def readable_margins_of(m):
    from flexlv.control.margins import readable_margins

    return readable_margins(m)
