"""Outcome classes of a flight (flexlv.flight.outcome): constructed cases and real flights."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexlv.core.engine import STATUS_CAUSES, STATUS_MODAL_RUNAWAY, STATUS_OK, run_flight
from flexlv.core.params import IX_GIMBAL, SimulationSettings, state_size
from flexlv.flight.outcome import (
    Outcome,
    OutcomeCriteria,
    classify_flight,
    sustained_growth,
    windowed_fraction,
)
from flexlv.flight.step import plant_substeps
from flexlv.model.prepared import prepare_vehicle

CRIT = OutcomeCriteria()
DT = 0.01
# trailing-20-s modal amplitude of the nominal Falcon 9 flights, recorded from flexlv's output
# in e34b5e3; the constructed cases use it only as a scale (their answers follow from it)
REF = 2.18e-3
# the same amplitude recorded again with the calibrated aerodynamics (decision #85: the
# stronger normal force damps the forced bending a little, -6 %)
NOMINAL_AMPLITUDE = 2.04e-3


@pytest.fixture(scope="module")
def falcon9():
    return prepare_vehicle("falcon9")


def blank(p, t_final: float = 100.0):
    """Times and a zero state history (unit quaternion) for the record ``p``."""
    t = np.arange(int(round(t_final / DT)) + 1) * DT
    x = np.zeros((t.size, state_size(p.engine_lambda.shape[0], p.n_modes)))
    x[:, 6] = 1.0
    return t, x


def set_mode(x, p, k: int, xi: np.ndarray, xi_dot: np.ndarray) -> None:
    ix = IX_GIMBAL + 4 * p.engine_lambda.shape[0]
    x[:, ix + k] = xi
    x[:, ix + p.n_modes + k] = xi_dot


def set_rates(x, p, rate: np.ndarray) -> None:
    n_ax = 2 * p.engine_lambda.shape[0]
    x[:, IX_GIMBAL + n_ax : IX_GIMBAL + 2 * n_ax] = rate[:, None]


def fly(vehicle, p, bending_filter: str, t_final: float | None = None):
    fcp = vehicle.flight_computer(bending_filter)
    # the modal limit of a 1-m deflection at the nozzle or sensor (simulate's default)
    peak = float(max(np.max(np.abs(p.phi_nozzle)), np.max(np.abs(p.phi_sensor)))) \
        if p.n_modes else 0.0
    s = SimulationSettings(t_final=p.burn_time if t_final is None else t_final,
                           substeps=plant_substeps(p, fcp.dt),
                           max_attitude_error=math.radians(30.0), max_rate=math.radians(40.0),
                           max_modal=1.0 / peak if peak else math.inf,
                           check_after=0.0, max_saturation_time=5.0)
    from flexlv.flight.simulate import initial_conditions

    x0, z0 = initial_conditions(p, fcp)
    times, states, *_, status = run_flight(x0, z0, p, fcp, s)
    return times, states, int(status)


def dispersed(p, f1: float, f2: float, s1: float, s2: float):
    """Mode 1 / mode 2 frequency and shape factors, both planes."""
    number = np.arange(p.n_modes) // 2 + 1
    fs = np.where(number == 1, 1 + f1, 1 + f2)
    ss = np.where(number == 1, 1 + s1, 1 + s2)
    rep = {"mode_omega": p.mode_omega * fs[None, :]}
    for name in ("phi_nozzle", "sigma_nozzle", "phi_sensor", "sigma_sensor"):
        rep[name] = getattr(p, name) * ss[None, :, None]
    return p._replace(**rep)


# ------------------------------------------------------------------------------------------
# constructed cases
# ------------------------------------------------------------------------------------------


def test_decaying_bending_transient_is_ok(falcon9):
    p = falcon9.params
    t, x = blank(p)
    w, z = float(p.mode_omega[0, 0]), float(p.mode_zeta[0])
    tau = np.clip(t - 40.0, 0.0, None)
    xi = np.where(t >= 40.0, 50 * REF * np.exp(-z * w * tau) * np.sin(w * tau), 0.0)
    xi = xi + 0.5 * REF  # a quasi-static forced deflection
    set_mode(x, p, 0, xi, np.gradient(xi, t))
    # the transient touches the rate limit once, briefly
    rate = np.where((t > 40.0) & (t < 40.3), p.act_rate_limit, 0.0)
    set_rates(x, p, rate)
    o = classify_flight(t, x, p, CRIT, STATUS_OK, REF)
    assert isinstance(o, Outcome)
    assert o.status == "ok" and o.cause == "" and math.isnan(o.onset_s)
    assert o.rate_limited_fraction == pytest.approx(0.15, abs=0.01)
    assert o.growth_rate_per_s < 0.0
    assert o.oscillation_amplitude < 2 * REF


def test_sustained_oscillation_on_the_rate_limit_is_a_limit_cycle(falcon9):
    p = falcon9.params
    t, x = blank(p)
    w = float(p.mode_omega[0, 0])
    on = t >= 40.0
    xi = np.where(on, 6000 * REF * np.sin(w * t), 0.0)
    set_mode(x, p, 0, xi, np.where(on, 6000 * REF * w * np.cos(w * t), 0.0))
    # the servo rate reverses every half period: no unbroken stretch lasts 0.06 s...
    rate = np.where(on, np.clip(3.0 * p.act_rate_limit * np.cos(w * t), -p.act_rate_limit,
                                p.act_rate_limit), 0.0)
    set_rates(x, p, rate)
    o = classify_flight(t, x, p, CRIT, STATUS_OK, REF)
    # ... but the servo is on its limit 78 % of the time
    assert o.status == "limit_cycle"
    assert "rate limit" in o.cause
    assert 40.0 <= o.onset_s < 40.1
    assert o.rate_limited_fraction == pytest.approx(0.78, abs=0.03)
    assert o.oscillation_frequency_hz == pytest.approx(w / (2 * np.pi), rel=0.01)
    assert o.oscillation_amplitude == pytest.approx(6000 * REF, rel=1e-3)
    assert abs(o.growth_rate_per_s) < 0.01
    # bending rotation at the sensor: |sigma_sensor| of mode 1 times its amplitude
    sig = float(np.hypot(p.sigma_sensor[0, 0, 1], p.sigma_sensor[0, 0, 2]))
    assert o.oscillation_amplitude_sensor_deg == pytest.approx(
        np.degrees(sig) * 6000 * REF, rel=1e-3)


def test_sustained_oscillation_off_the_limit_is_a_limit_cycle_against_the_nominal(falcon9):
    p = falcon9.params
    t, x = blank(p)
    w = float(p.mode_omega[-1, 2])  # second bending mode, in z
    xi = 20 * REF * np.sin(w * t)
    set_mode(x, p, 2, xi, 20 * REF * w * np.cos(w * t))
    o = classify_flight(t, x, p, CRIT, STATUS_OK, REF)
    assert o.status == "limit_cycle" and "sustained" in o.cause
    assert o.rate_limited_fraction == 0.0
    assert o.oscillation_frequency_hz == pytest.approx(w / (2 * np.pi), rel=0.01)
    # without a reference there is no amplitude criterion
    assert classify_flight(t, x, p, CRIT, STATUS_OK).status == "ok"


def slow_growth_history(p, rate_per_s: float, start_s: float, t_final: float = 165.0):
    """A mode-1 oscillation at its own frequency, decayed to 0.5 x the nominal level, that
    grows at ``rate_per_s`` from ``start_s`` on, over a quasi-static deflection that follows
    a max-q-like profile (the forced bending a flight always has)."""
    t, x = blank(p, t_final)
    w = float(p.mode_omega[0, 0])
    amp = 0.5 * REF * np.exp(rate_per_s * np.clip(t - start_s, 0.0, None))
    quasi_static = 5 * REF * np.sin(np.pi * t / t_final) ** 2
    xi = quasi_static + amp * np.sin(w * t)
    set_mode(x, p, 0, xi, np.gradient(xi, t))
    return t, x


def test_slow_bending_growth_is_a_slow_divergence_with_its_window(falcon9):
    # issue 28: 0.03 1/s over 100-165 s (7x), below the trailing-window criterion's
    # 0.1 1/s and never 10 x nominal: ok before, now diverged with the window
    p = falcon9.params
    t, x = slow_growth_history(p, 0.03, 100.0)
    o = classify_flight(t, x, p, CRIT, STATUS_OK, REF)
    assert o.growth_rate_per_s < CRIT.growth_rate_per_s
    assert o.oscillation_amplitude < CRIT.amplitude_ratio * REF
    assert o.status == "diverged" and o.cause.startswith("slow divergence")
    # the stretch found is the growth: from about 100 s to the end, 7x (exp(0.03 x 65))
    assert o.slow_growth_start_s == pytest.approx(100.0, abs=6.0)
    assert o.slow_growth_end_s == pytest.approx(165.0, abs=1.5)
    assert o.slow_growth_factor == pytest.approx(math.exp(0.03 * 65.0), rel=0.25)
    assert o.onset_s == o.slow_growth_start_s
    # the quasi-static deflection alone (it rises 0 -> 5x nominal to max q) is not growth
    t, x = slow_growth_history(p, 0.0, 100.0)
    o = classify_flight(t, x, p, CRIT, STATUS_OK, REF)
    assert o.status == "ok" and o.slow_growth_factor < CRIT.slow_growth_factor


def test_a_transient_step_in_the_bending_is_not_a_slow_divergence(falcon9):
    # a gust's or an engine-out's excitation: the level jumps 8x at 60 s, then decays at
    # 0.05 1/s; a step, not an exponential growth (the fit's R^2 rejects it)
    p = falcon9.params
    t, x = blank(p, 165.0)
    w = float(p.mode_omega[0, 0])
    amp = np.where(t < 60.0, 0.5 * REF, 4.0 * REF * np.exp(-0.05 * np.clip(t - 60.0, 0, None)))
    xi = amp * np.sin(w * t)
    set_mode(x, p, 0, xi, np.gradient(xi, t))
    o = classify_flight(t, x, p, CRIT, STATUS_OK, REF)
    assert o.status == "ok" and o.slow_growth_factor < CRIT.slow_growth_factor


@pytest.mark.parametrize("fraction, frequency_of_mode1, expected", [
    (0.2, 1.0, "limit_cycle"),   # the Electron-class case: the gimbals chatter at bending
    (0.05, 1.0, "ok"),           # below 10 % of the rate limit
    (0.2, 0.1, "ok"),            # a slow (rigid-body) motion, however large
])
def test_a_single_flight_is_judged_on_its_gimbals(falcon9, fraction, frequency_of_mode1,
                                                  expected):
    # issue 28 item 2: no campaign reference; a sustained oscillation of the gimbal rate
    # at a bending frequency, off the rate limit and with a small bending rotation at the
    # sensor, is a limit cycle with its frequency
    p = falcon9.params
    t, x = blank(p, 60.0)
    w = float(np.min(p.mode_omega[-1])) * frequency_of_mode1
    limit = float(np.min(p.act_rate_limit))
    set_rates(x, p, fraction * limit * np.sin(w * t))
    set_mode(x, p, 0, 0.5 * REF * np.sin(w * t), 0.5 * REF * w * np.cos(w * t))
    o = classify_flight(t, x, p, CRIT, STATUS_OK)
    assert o.status == expected
    if frequency_of_mode1 == 1.0:
        # a 1-s chunk holds a non-integer number of cycles: its least-squares line takes
        # a part of the sinusoid and the residual's peak exceeds the amplitude by <= 10 %
        assert o.gimbal_oscillation_fraction == pytest.approx(fraction, rel=0.15)
    if expected != "ok":
        assert "gimbals" in o.cause
        assert o.oscillation_frequency_hz == pytest.approx(w / (2 * np.pi), rel=0.05)


def test_unbounded_growth_is_diverged(falcon9):
    p = falcon9.params
    t, x = blank(p)
    w, sigma = float(p.mode_omega[0, 0]), 0.3
    env = REF * np.exp(sigma * np.clip(t - 50.0, 0.0, None))
    set_mode(x, p, 0, env * np.sin(w * t), env * (w * np.cos(w * t) + sigma * np.sin(w * t)))
    o = classify_flight(t, x, p, CRIT, STATUS_OK, REF)
    assert o.status == "diverged" and "growing" in o.cause
    assert o.growth_rate_per_s == pytest.approx(sigma, rel=0.05)
    # dated where it passed growth_min_ratio x nominal: ln(3) / 0.3 = 3.7 s after 50 s
    assert 50.0 < o.onset_s < 56.0
    assert classify_flight(t, x, p, CRIT, STATUS_OK).status == "diverged"


def test_engine_failures_stay_diverged_with_their_cause(falcon9):
    p = falcon9.params
    t, x = blank(p, 12.34)
    o = classify_flight(t, x, p, CRIT, STATUS_MODAL_RUNAWAY, REF)
    assert o.status == "diverged"
    assert o.cause == STATUS_CAUSES[STATUS_MODAL_RUNAWAY]
    assert o.onset_s == pytest.approx(12.34)
    x[-1, 0] = np.nan
    assert classify_flight(t, x, p, CRIT, STATUS_OK).status == "diverged"


def test_windowed_fraction_counts_a_broken_stretch():
    t = np.arange(1001) * DT
    flags = (np.arange(1001) // 3) % 2 == 0  # 0.03 s on, 0.03 s off
    ends, frac = windowed_fraction(t, flags, 2.0)
    assert t[ends[0]] == pytest.approx(2.0)
    assert np.all(np.abs(frac - 0.5) < 0.02)
    ends, frac = windowed_fraction(t[:50], flags[:50], 2.0)  # shorter than the window
    assert ends.tolist() == [49] and frac[0] == pytest.approx(np.mean(flags[:50]))


def test_criteria_are_validated():
    with pytest.raises(ValueError):
        OutcomeCriteria(riding_fraction=1.5)
    with pytest.raises(ValueError):
        OutcomeCriteria(window_s=0.0)
    with pytest.raises(ValueError):
        OutcomeCriteria(envelope_chunks=2)
    with pytest.raises(AttributeError):
        CRIT.window_s = 1.0  # frozen


# ------------------------------------------------------------------------------------------
# real flights
# ------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def nominal_notch(falcon9):
    p = falcon9.params
    t, x, st = fly(falcon9, p, "notch")
    return p, classify_flight(t, x, p, CRIT, st)


@pytest.mark.regression  # its numbers recorded from flexlv's flights (NOMINAL_AMPLITUDE)
def test_nominal_flights_are_ok(falcon9, nominal_notch):
    p, o = nominal_notch
    assert o.status == "ok" and o.rate_limited_fraction == 0.0
    assert o.oscillation_amplitude == pytest.approx(NOMINAL_AMPLITUDE, rel=0.05)
    assert o.growth_rate_per_s < 0.0
    t, x, st = fly(falcon9, p, "elliptic")
    assert classify_flight(t, x, p, CRIT, st, o.oscillation_amplitude).status == "ok"


@pytest.fixture(scope="module")
def unfiltered(falcon9, nominal_notch):
    p, ref = nominal_notch
    t, x, st = fly(falcon9, p, "none")
    return p, t, x, st, classify_flight(t, x, p, CRIT, st, ref.oscillation_amplitude)


def test_unfiltered_flight_rides_its_rate_limit_to_burnout(unfiltered):
    # the unfiltered loop is unstable; the servo's rate is held at its limit (never past
    # it) and the flight flies on to burnout, judged a limit cycle on the rate limit
    p, t, x, st, o = unfiltered
    assert st == STATUS_OK and t[-1] == pytest.approx(p.burn_time)
    assert o.status == "limit_cycle" and "rate limit" in o.cause
    n_ax = 2 * p.engine_lambda.shape[0]
    rates = x[:, IX_GIMBAL + n_ax : IX_GIMBAL + 2 * n_ax]
    assert np.max(np.abs(rates)) <= p.act_rate_limit  # never past its limit


@pytest.mark.regression  # its numbers recorded from flexlv's flights in e34b5e3
def test_unfiltered_flight_is_caught_within_seconds(unfiltered):
    # the servo first rides its rate limit at 2.6 s; the flight flies on to 165 s
    *_, o = unfiltered
    assert 2.0 < o.onset_s <= 8.0
    assert o.rate_limited_fraction > 0.8


@pytest.mark.regression  # its numbers recorded from flexlv's flights in e34b5e3
def test_notch_corner_beyond_its_margin_is_a_limit_cycle(falcon9, nominal_notch):
    # +5.6 % mode-1 frequency, -5.6 % mode-2 frequency, +5.6 % mode-1 shape: the servo
    # rides its rate limit about half the time from ~136 s, 6,300 x the nominal amplitude
    p0, ref = nominal_notch
    p = dispersed(p0, 0.056, -0.056, 0.056, -0.056)
    t, x, st = fly(falcon9, p, "notch")
    o = classify_flight(t, x, p, CRIT, st, ref.oscillation_amplitude)
    assert o.status == "limit_cycle"
    assert 120.0 < o.onset_s < 150.0
    assert 0.4 < o.rate_limited_fraction < 0.7
    assert o.oscillation_amplitude / ref.oscillation_amplitude > 1000.0
    assert o.oscillation_frequency_hz == pytest.approx(
        float(p.mode_omega[0, 0]) / (2 * np.pi), rel=0.02)
    # the opposite corner of mode 1 is inside the margin
    q = dispersed(p0, -0.056, -0.056, -0.056, -0.056)
    t, x, st = fly(falcon9, q, "notch")
    assert classify_flight(t, x, q, CRIT, st, ref.oscillation_amplitude).status == "ok"


def gusty_wind() -> tuple[np.ndarray, np.ndarray]:
    """A 10-m/s shear with five 1-cosine gusts of 20-30 m/s (east) and half that (north)."""
    alt = np.arange(0.0, 80000.0, 25.0)
    wind = np.zeros((alt.size, 3))
    wind[:, 1] = 10.0 * np.minimum(alt / 10000.0, 1.0)
    for a0, amp, half in ((1500, 20, 200), (5000, 25, 300), (9000, 30, 400),
                          (12000, -30, 300), (20000, 25, 500)):
        m = (alt >= a0) & (alt <= a0 + 2 * half)
        g = amp * 0.5 * (1 - np.cos(np.pi * (alt[m] - a0) / half))
        wind[m, 1] += g
        wind[m, 0] += 0.5 * g
    return alt, np.ascontiguousarray(wind)


@pytest.mark.regression  # its numbers recorded from flexlv's flights in e34b5e3
def test_rigid_flight_with_wind_gusts_is_ok(falcon9):
    alt, wind = gusty_wind()
    p = falcon9.plant(rigid=True)._replace(wind_alt=alt, wind_ned=wind)
    t, x, st = fly(falcon9, p, "elliptic")
    o = classify_flight(t, x, p, CRIT, st)
    assert o.status == "ok" and o.oscillation_amplitude == 0.0
    # with a servo slowed to 2.5 deg/s the gusts put it on its rate limit for 0.8 s: a
    # window rides the limit (40 %) but not for riding_hold_s, so it is still ok (2 deg/s
    # before the calibrated aerodynamics, decision #85: the gusts' normal force is now
    # 1.93 times larger, and at 2 deg/s the rate limit is held into gimbal saturation)
    slow = p._replace(act_rate_limit=math.radians(2.5))
    t, x, st = fly(falcon9, slow, "elliptic")
    o = classify_flight(t, x, slow, CRIT, st)
    assert st == STATUS_OK and o.status == "ok"
    assert 0.3 < o.rate_limited_fraction < 0.5


def test_large_oscillation_at_the_sensor_is_a_limit_cycle_without_a_reference(falcon9):
    # a +-1 deg bending rotation at the IMU (the Saturn V notch flight held +-1.3 deg)
    p = falcon9.params
    t, x = blank(p)
    w = float(p.mode_omega[0, 0])
    assert p.mode_fuel_nodes.shape[0] == 1  # Falcon 9: modes fixed over the burn
    sig = float(np.hypot(p.sigma_sensor[0, 0, 1], p.sigma_sensor[0, 0, 2]))
    a = np.radians(1.0) / sig
    set_mode(x, p, 0, a * np.sin(w * t), a * w * np.cos(w * t))
    o = classify_flight(t, x, p, CRIT, STATUS_OK)
    assert o.status == "limit_cycle" and "deg at the sensor" in o.cause
    assert o.oscillation_amplitude_sensor_deg == pytest.approx(1.0, rel=0.05)


@pytest.mark.parametrize("t_final", [8.0, 12.0, 40.0])
def test_truncated_nominal_flights_are_ok(falcon9, t_final):
    # the pitch-over excites the modes at ~10 s and the forced response grows towards
    # max-q: a slope fitted on a short trailing window is not a divergence
    p = falcon9.params
    t, x, st = fly(falcon9, p, "notch", t_final=t_final)
    assert classify_flight(t, x, p, CRIT, st).status == "ok"


def test_a_runaway_out_of_a_limit_cycle_names_it(falcon9):
    p = falcon9.params
    t, x = blank(p, 50.0)
    w = float(p.mode_omega[0, 0])
    set_rates(x, p, np.where(t >= 20.0, np.clip(3.0 * p.act_rate_limit * np.cos(w * t),
                                                -p.act_rate_limit, p.act_rate_limit), 0.0))
    o = classify_flight(t, x, p, CRIT, STATUS_MODAL_RUNAWAY, REF)
    assert o.status == "diverged" and o.onset_s == pytest.approx(50.0)
    assert o.cause.startswith(STATUS_CAUSES[STATUS_MODAL_RUNAWAY])
    assert "rate limit from 20.00 s" in o.cause


def test_the_verdict_reads_the_fuel_schedule_on_the_burn_clock():
    # an engine out slows the propellant flow (the burn clock): the modal frequencies the
    # verdict's envelope uses follow the fuel fraction the dynamics flew, not the plain
    # schedule (which would be 0.1 of the tank early at the end of the flight)
    from flexlv.core.dynamics import vehicle_fuel
    from flexlv.core.outputs import fuel_fractions
    from flexlv.flight.simulate import SimulationOptions, disturbed_records
    from flexlv.model.engines import EngineFailure

    v = prepare_vehicle("falcon9")
    fcp = v.flight_computer("elliptic")
    p, _ = disturbed_records(v.file, v.params, fcp,
                             SimulationOptions(engine_out=(EngineFailure(1, 0.0),)))
    assert p.burn_clock_on
    times = np.linspace(0.0, 165.0, 34)
    got = fuel_fractions(times, p)
    np.testing.assert_array_equal(got, [vehicle_fuel(t, p)[0] for t in times])
    plain = fuel_fractions(times, v.params)
    # 8 of 9 engines from lift-off: at 165 s the clock reads 8/9 of it, plus what the
    # failed engine burns while its thrust decays (a transient of a fraction of a second:
    # below 3e-4 of the tank over the 165-s schedule)
    assert got[-1] - plain[-1] == pytest.approx((1.0 - 8.0 / 9.0) * (p.fuel_start - p.fuel_end),
                                                abs=3e-4)


def _sustained_growth_loop(t_mid, amp, c):
    """The stretch search of ``sustained_growth`` the long way (decision #100: one start
    at a time, as it was written before the stretches were computed together)."""
    n = t_mid.shape[0]
    step = float(t_mid[1] - t_mid[0]) if n > 1 else 0.0
    if n < 2 or t_mid[-1] - t_mid[0] + step < c.slow_min_window_s or not np.all(amp > 0.0):
        return math.nan, math.nan, math.nan
    y = np.log(amp)
    min_len = int(math.ceil(c.slow_min_window_s / step))
    stride = max(1, int(round(5.0 / step)))
    S1, S2, Sy, Syy, Sty = (np.concatenate(([0.0], np.cumsum(v))) for v in
                            (t_mid, t_mid * t_mid, y, y * y, t_mid * y))
    best = (1.0, math.nan, math.nan)
    for a in range(0, n - min_len + 1, stride):
        b = np.arange(a + min_len, n + 1, stride)
        if b[-1] != n:
            b = np.append(b, n)
        m = (b - a).astype(float)
        st, stt = S1[b] - S1[a], S2[b] - S2[a]
        sy, syy, sty = Sy[b] - Sy[a], Syy[b] - Syy[a], Sty[b] - Sty[a]
        vt, vy, cov = stt - st * st / m, syy - sy * sy / m, sty - st * sy / m
        with np.errstate(divide="ignore", invalid="ignore"):
            slope = cov / vt
            r2 = np.where(vy > 0.0, cov * cov / (vt * vy), 0.0)
        factor = np.exp(slope * (t_mid[b - 1] - t_mid[a] + step))
        good = (slope > 0.0) & (r2 >= c.slow_min_r2)
        if np.any(good):
            i = int(np.argmax(np.where(good, factor, 0.0)))
            if factor[i] > best[0]:
                best = (float(factor[i]), a, int(b[i]))
    if not math.isfinite(best[1]) and best[0] == 1.0:
        return best
    factor, a, b = best
    low = amp[a:b]
    start = a + int(np.nonzero(low <= 1.2 * np.min(low))[0][-1])
    if b - start >= 3:
        slope = float(np.polyfit(t_mid[start:b], y[start:b], 1)[0])
        factor = math.exp(slope * (t_mid[b - 1] - t_mid[start] + step))
    return factor, float(t_mid[start] - 0.5 * step), float(t_mid[b - 1] + 0.5 * step)


def test_sustained_growth_takes_every_stretch_at_once_to_the_bit():
    """The stretches computed together (decision #100) give the loop's growth, start and
    end to the bit, ties (rounded amplitudes) and flat or short records included."""
    rng = np.random.default_rng(7)
    for trial in range(400):
        n = int(rng.integers(2, 200))
        step = float(rng.choice([0.5, 1.0, 2.0, 0.37]))
        t = 3.0 + step * np.arange(n)
        amp = np.exp(np.cumsum(rng.normal(rng.normal(0.0, 0.05), 0.1 * rng.random(), n)))
        if trial % 5 == 0:
            amp = np.round(amp, 1) + 0.1
        want = np.asarray(_sustained_growth_loop(t, amp, CRIT))
        got = np.asarray(sustained_growth(t, amp, CRIT))
        assert got.tobytes() == want.tobytes(), (trial, got, want)
