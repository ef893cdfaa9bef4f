"""The compiled passes of a run's verdict and metrics against their numpy (or per-sample)
definitions, to the bit, on real flights: a campaign's records must not change by a
rounding when the arithmetic moves into :mod:`flexlv.core.outputs`.

- :func:`flexlv.core.outputs.pairwise_sum` is numpy's pairwise sum (of a block: longer
  chunks are numpy's own);
- :func:`flexlv.flight.outcome.oscillation_chunks` (compiled
  :func:`flexlv.core.outputs.chunk_oscillation`) is its numpy form, the gimbal column's
  pick is ``argmax(ptp)``;
- :func:`flexlv.core.outputs.window_fractions` is numpy's windows and counts;
- ``_line_fit`` is ``np.polyfit(x, y, 1)``;
- :func:`flexlv.core.outputs.run_metrics` (maxima taken the short way) is the maximum of
  its per-sample values;
- :func:`flexlv.campaigns.factors.draw_factors` draws as the loop it replaced did.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from flexlv.campaigns.factors import corner_factors, dispersion_factors, draw_factors
from flexlv.campaigns.runs import campaign_setup_of, fly_dispersed
from flexlv.campaigns.spec import CampaignSpec, paper_dispersions
from flexlv.core.dynamics import air_data_t, modal_value, vehicle_fuel
from flexlv.core.interpolation import grid_index
from flexlv.core.outputs import (
    METRIC_NAMES,
    PAIRWISE_BLOCK,
    chunk_oscillation,
    limit_flags,
    pairwise_sum,
    run_metrics,
    window_fractions,
)
from flexlv.core.params import IX_GIMBAL, IX_QUAT
from flexlv.core.rotations import dcm_tuple
from flexlv.flight import outcome
from flexlv.flight.outcome import OutcomeCriteria, classify_flight, oscillation_chunks

CRIT = OutcomeCriteria()


def numpy_chunks(times: np.ndarray, xi: np.ndarray, chunk_s: float):
    """``oscillation_chunks`` as numpy computed it (decision #100's form, ed652a9)."""
    n = times.shape[0]
    dt = (times[-1] - times[0]) / max(n - 1, 1)
    m = max(4, int(round(chunk_s / dt))) if dt > 0.0 else n
    k = n // m
    if k == 0:
        return np.zeros(0), np.zeros(0)
    tt = times[: k * m].reshape(k, m)
    s = (np.arange(m) - 0.5 * (m - 1))[None, :]
    amp = np.zeros(k)
    for j in range(xi.shape[1]):
        y = xi[: k * m, j].reshape(k, m)
        ym = y.mean(axis=1, keepdims=True)
        slope = ((y - ym) * s).sum(axis=1, keepdims=True) / (s * s).sum()
        amp = np.maximum(amp, np.max(np.abs(y - ym - slope * s), axis=1))
    return tt.mean(axis=1), amp


def numpy_windows(times: np.ndarray, flags: np.ndarray, window_s: float):
    """The windows and flagged fractions as numpy searched and counted them."""
    ends = np.nonzero(times - times[0] >= window_s * (1.0 - 1e-9))[0]
    starts = np.searchsorted(times, times[ends] - window_s * (1.0 - 1e-9), side="right")
    count = np.concatenate(([0], np.cumsum(flags.astype(np.int64))))
    return ends, starts, (count[ends + 1] - count[starts]) / (ends + 1 - starts)


@njit(cache=True)
def per_sample_metrics(times, states, errors, p, check_after):  # noqa: ANN001, ANN201
    """``run_metrics`` as it was written (ed652a9): every sample's values, each maximum
    taken as it comes."""
    n_eng = p.engine_lambda.shape[0]
    ig_rate = IX_GIMBAL + 2 * n_eng
    ix_xi = IX_GIMBAL + 4 * n_eng
    r2d = 180.0 / np.pi
    out = np.zeros(8)
    for k in range(times.shape[0]):
        x = states[k]
        if times[k] >= check_after:
            for j in range(3):
                out[j] = max(out[j], abs(errors[k, j]) * r2d)
        for j in range(2 * n_eng):
            out[3] = max(out[3], abs(x[IX_GIMBAL + j]) * r2d)
            out[4] = max(out[4], abs(x[ig_rate + j]) * r2d)
        if p.n_modes > 0:
            f, _, _ = vehicle_fuel(times[k], p)
            mi, mw = grid_index(p.mode_fuel_nodes, f)
            sy = sz = 0.0
            for j in range(p.n_modes):
                sy += modal_value(p.phi_sensor, mi, mw, j, 1) * x[ix_xi + j]
                sz += modal_value(p.phi_sensor, mi, mw, j, 2) * x[ix_xi + j]
            out[5] = max(out[5], np.sqrt(sy * sy + sz * sz))
        c = dcm_tuple(x[IX_QUAT], x[IX_QUAT + 1], x[IX_QUAT + 2], x[IX_QUAT + 3])
        (vx, vy, vz), _, _, rho, _ = air_data_t(x, c, p.wind_alt, p.wind_ned)
        speed2 = vx * vx + vy * vy + vz * vz
        qbar = 0.5 * rho * speed2
        alpha_t = np.arctan2(np.sqrt(vy * vy + vz * vz), vx) if speed2 > 1e-18 else 0.0
        out[6] = max(out[6], qbar * alpha_t * r2d)
        out[7] = max(out[7], qbar)
    return out


@pytest.fixture(scope="module")
def flights():
    """Three Falcon 9 runs of a notch campaign at +-34 %: ok (0), riding the rate limit
    (4), a slow divergence (3)."""
    spec = CampaignSpec(vehicle="falcon9", bending_filter="notch", runs=100,
                        dispersions=paper_dispersions(0.34))
    setup = campaign_setup_of(spec.to_dict())
    out = []
    for i in (0, 3, 4):
        _, factors = draw_factors(setup.spec, i, setup.n_modes_per_plane, setup.n_engines)
        out.append(fly_dispersed(setup, factors, i))
    return setup, out


def test_pairwise_sum_is_numpys():
    rng = np.random.default_rng(11)
    for n in range(0, PAIRWISE_BLOCK + 1):
        for _ in range(3):
            a = rng.standard_normal(n) * 10.0 ** rng.uniform(-8, 8) + rng.standard_normal()
            assert 0.0 + pairwise_sum(a, n) == np.add.reduce(a), n
            assert 0.0 + pairwise_sum(np.concatenate((a, [1.0])), n) == np.add.reduce(a)


def test_chunks_are_numpys_on_real_flights(flights):
    setup, fls = flights
    p = setup.params
    n_ax = 2 * p.engine_lambda.shape[0]
    ix_xi, nf = IX_GIMBAL + 2 * n_ax, int(p.n_modes)
    for fl in fls:
        xi = fl.states[:, ix_xi:ix_xi + nf]
        want = numpy_chunks(fl.times, xi, CRIT.onset_chunk_s)
        got = oscillation_chunks(fl.times, xi, CRIT.onset_chunk_s, compiled=True)
        assert all(g.tobytes() == w.tobytes() for g, w in zip(got, want, strict=True))
        # in place from a row on, and the gimbal rate that moves most (argmax of ptp)
        row0 = fl.times.shape[0] - 2001
        rates = fl.states[row0:, IX_GIMBAL + n_ax:IX_GIMBAL + 2 * n_ax]
        j = int(np.argmax(np.ptp(rates, axis=0)))
        _, want_amp = numpy_chunks(fl.times[row0:], rates[:, j:j + 1], CRIT.onset_chunk_s)
        _, amp, picked = chunk_oscillation(fl.times, fl.states, row0, IX_GIMBAL + n_ax, n_ax,
                                           100, True)
        assert picked == j and amp.tobytes() == want_amp.tobytes()


def test_chunks_are_numpys_at_other_lengths_and_with_nans():
    rng = np.random.default_rng(12)
    for trial in range(60):
        n, dt = int(rng.integers(5, 1500)), float(rng.choice([0.01, 0.005, 0.0125, 0.04]))
        t = 7.0 + dt * np.arange(n)
        x = rng.standard_normal((n, 9)) * 10.0 ** rng.uniform(-9, 2) + np.linspace(0, 3, n)[:, None]
        if trial % 10 == 0:
            x[int(rng.integers(0, n)), 3] = np.nan
        chunk = float(rng.choice([1.0, 2.0, 0.37]))
        want = numpy_chunks(t, x[:, 2:6], chunk)
        got = oscillation_chunks(t, x[:, 2:6], chunk, compiled=True)
        assert all(g.tobytes() == w.tobytes() for g, w in zip(got, want, strict=True)), trial


def test_windows_are_numpys_on_real_flights(flights):
    setup, fls = flights
    p = setup.params
    n_ax = 2 * p.engine_lambda.shape[0]
    for fl in fls:
        _, rate_on, pos_on = limit_flags(fl.states, IX_GIMBAL + n_ax, IX_GIMBAL, n_ax,
                                         p.act_rate_limit * (1.0 - 1e-6),
                                         p.act_pos_limit * (1.0 - 1e-6))
        ends, starts, rate, pos, done = window_fractions(fl.times, rate_on, pos_on,
                                                         2.0 * (1.0 - 1e-9))
        e, s, r = numpy_windows(fl.times, rate_on, 2.0)
        assert done and np.array_equal(ends, e) and np.array_equal(starts, s)
        assert rate.tobytes() == r.tobytes()
        assert pos.tobytes() == numpy_windows(fl.times, pos_on, 2.0)[2].tobytes()
    assert np.max(r) > 0.5  # the limit cycle's fraction was counted
    t = np.array([0.0, 2.0, 1.0, 3.0, 4.0])  # times that do not increase: numpy's then
    assert not window_fractions(t, t > 1.0, t > 2.0, 1.0)[4]


def test_line_fit_is_polyfit(flights):
    _, fls = flights
    rng = np.random.default_rng(13)
    for fl in fls:
        tt = fl.times[-2001:] - fl.times[-2001]
        for col in range(50, 57):
            y = fl.states[-2001:, col]
            assert outcome._line_fit(tt, y).tobytes() == np.polyfit(tt, y, 1).tobytes()
    for _ in range(200):
        n = int(rng.integers(2, 400))
        x = np.sort(rng.uniform(0.0, 50.0, n))
        y = rng.standard_normal(n) * 10.0 ** rng.uniform(-9, 3)
        assert outcome._line_fit(x, y).tobytes() == np.polyfit(x, y, 1).tobytes()


def test_metrics_are_the_per_sample_maxima(flights):
    setup, fls = flights
    for fl in fls:
        got = run_metrics(fl.times, fl.states, fl.errors, fl.params, 5.0)
        want = per_sample_metrics(fl.times, fl.states, fl.errors, fl.params, 5.0)
        assert got.tobytes() == want.tobytes()
        assert got.shape == (len(METRIC_NAMES),) and got[6] > 0.0
    # a log with NaN samples and a reversed flow: the NaNs passed over alike, every
    # arctan2 branch taken
    fl = fls[0]
    states = fl.states[:3000].copy()
    states[100:110, IX_GIMBAL + 3] = np.nan
    states[200:220, 3] *= -1.0  # body-axis velocity backwards
    states[300, 4] = np.nan
    got = run_metrics(fl.times[:3000], states, fl.errors[:3000], fl.params, 0.0)
    want = per_sample_metrics(fl.times[:3000], states, fl.errors[:3000], fl.params, 0.0)
    assert got.tobytes() == want.tobytes()


def test_the_verdict_does_not_depend_on_the_layout(flights):
    setup, fls = flights
    fl = fls[1]
    want = classify_flight(fl.times, fl.states, fl.params, CRIT, fl.status,
                           setup.reference_modal_amplitude)
    strided = np.asfortranarray(fl.states)
    got = classify_flight(list(fl.times), strided, fl.params, CRIT, fl.status,
                          setup.reference_modal_amplitude)
    for a, b in zip(got, want, strict=True):
        assert a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))


def test_the_compiled_passes_give_numpys_verdict(flights):
    """A campaign's runs (``compiled_passes=True``) and a single flight (numpy's passes)
    get the same verdict to the bit, on an ok flight, a limit cycle and a slow
    divergence (decision #105)."""
    setup, fls = flights
    statuses = set()
    for fl in fls:
        args = (fl.times, fl.states, fl.params, CRIT, fl.status,
                setup.reference_modal_amplitude)
        want = classify_flight(*args)
        got = classify_flight(*args, compiled_passes=True)
        statuses.add(want.status)
        for a, b in zip(got, want, strict=True):
            assert a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))
    assert statuses == {"ok", "limit_cycle", "diverged"}


def test_draw_factors_draws_as_the_loop_did():
    spec = CampaignSpec(vehicle="falcon9", runs=64, dispersions=paper_dispersions(0.2))
    for index in (0, 5, 17, 40):
        ss = np.random.SeedSequence([int(spec.seed), index])
        rng = np.random.default_rng(ss)
        corner = corner_factors(spec, 4, 9)
        is_corner = index < 2 ** len(corner) if corner else False
        want = {}
        for d in spec.dispersions:
            for f in dispersion_factors(d, 4, 9):
                if f.column == "engine_out_engine":
                    want[f] = float(rng.integers(9))
                    continue
                if d.distribution == "uniform":
                    u = float(rng.uniform(-d.half_width, d.half_width))
                    if is_corner and d.corners:
                        u = d.half_width if (index >> corner.index(f)) & 1 else -d.half_width
                elif d.distribution == "normal":
                    u = float(rng.normal(d.mean, d.sigma))
                else:
                    u = float(d.values[index % len(d.values)])
                want[f] = abs(u) if f.column == "engine_out_t_s" else u
        _, got = draw_factors(spec, index, 4, 9)
        assert list(got.items()) == list(want.items())
