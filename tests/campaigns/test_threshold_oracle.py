"""Independent checks of the robustness thresholds, on both sides of each (issue 30, item 1).

**Linear.** flexlv's linear threshold (``linear_robustness_threshold``) rescales the
nominal channel models (``disperse_channel``) and closes them with its batched flight loop.
Here each corner of the dispersion box is built as a *vehicle*: the record's modal
frequencies and mode shapes (``phi`` and ``sigma`` at the nozzle and the sensor) scaled,
the full nonlinear dynamics linearised again by finite differences about the nominal
trajectory (``linearize_point``), the pitch or yaw channel taken out, and the loop closed
by tests/flight_loop_oracle.py (servo, exact zero-order hold with scipy, the law and the
flight computer's filter sections; nothing of flexlv's loop assembly). The corners are
enumerated here (every sign of every mode number's frequency and shape factor: 16 for
two modes per plane). At flexlv's threshold every corner must be stable at every time
checked (every 10 s and the critical time, both channels); one bisection bracket above it
a corner must be unstable at the critical time in the critical channel. A closed-loop
pole is unstable when it grows faster than the neutral tolerance ``ln(1.02) / 200 s``
(tests/margin_oracles.py, docs/decisions.md #71).

**Nonlinear.** The recorded nonlinear thresholds (test_verdicts.py: 16 corners + 8 seeded
random runs per level) are flown on both sides: every run ok at the stable level, a run
not ok at the first unstable level; and the test judges those flights itself from their
attitude-error histories, without flexlv's outcome classifier: the oscillation (the error
less its 1-s moving average) late in the flight either sits far above the nominal
flight's (a limit cycle) or grows (a divergence) in the failing runs, and does neither in
the same runs one level down.
"""

from __future__ import annotations

import itertools
import tomllib

import numpy as np
import pytest

from flexlv.campaigns.campaign import run_campaign
from flexlv.campaigns.linear_robustness import linear_robustness_threshold
from flexlv.campaigns.runs import error_history
from flexlv.campaigns.spec import CampaignSpec, paper_dispersions
from flexlv.campaigns.surrogate import linear_surrogate
from flexlv.flight.simulate import SimulationOptions, simulate
from flexlv.linear.linearize import (
    linearize_point,
    linearize_trajectory,
    pitch_channel,
    yaw_channel,
)
from flexlv.model.build import flight_computer_params, vehicle_modes, vehicle_params
from flexlv.model.prepared import prepare_vehicle
from flexlv.model.vehicle import load_vehicle, resolve_vehicle_path
from flight_loop_oracle import FlightLoop
from margin_oracles import NEUTRAL_RATE_PER_S

#: Times [s] at which every corner of the stable level is checked (and the critical time).
CHECK_TIMES = tuple(float(t) for t in range(10, 161, 10))
#: The filter sections of the flight computer's channels (roll, pitch, yaw).
SOS_ROW = {"pitch": 1, "yaw": 2}


@pytest.fixture(scope="module")
def falcon9():
    vehicle = prepare_vehicle("falcon9")
    vf = load_vehicle("falcon9")
    path = resolve_vehicle_path("falcon9")
    modes = vehicle_modes(vf, str(path))
    p = vehicle_params(vf, modes=modes)
    identity = np.tile(np.array([1.0, 0.0, 0.0, 1.0, 0.0, 0.0]), (3, 1, 1))
    fcp = flight_computer_params(vf, filter_sos=identity)
    nominal = simulate(vf, SimulationOptions(rigid=True))  # the linearisation trajectory
    doc = tomllib.loads(path.read_text())
    # mode number of each mode (1st, 2nd ... of its plane), counted here from the planes
    seen: dict[str, int] = {}
    numbers = []
    for plane in modes.planes:
        seen[plane] = seen.get(plane, 0) + 1
        numbers.append(seen[plane])
    return {"vehicle": vehicle, "lin": linearize_trajectory(vehicle), "p": p, "fcp": fcp,
            "nominal": nominal, "doc": doc, "planes": modes.planes,
            "numbers": np.array(numbers)}


def _corner_growth(f9: dict, bending_filter: str, level: float, t: float,
                   channels: tuple[str, ...]) -> dict[str, float]:
    """Largest closed-loop growth rate [1/s] over the corners of the box ``1 +- level`` at
    ``t`` [s], per channel, each corner a dispersed vehicle linearised again."""
    n = int(f9["numbers"].max())
    worst = dict.fromkeys(channels, -np.inf)
    for signs in itertools.product((-1.0, 1.0), repeat=2 * n):
        poles = _dispersed_poles(f9, bending_filter, 1.0 + level * np.asarray(signs[:n]),
                                 1.0 + level * np.asarray(signs[n:]), t, channels)
        for ch, (z, period) in poles.items():
            z = np.abs(z)
            worst[ch] = max(worst[ch], float(np.max(np.log(z[z > 0.0]))) / period)
    return worst


def _dispersed_poles(f9: dict, bending_filter: str, freq: np.ndarray, shape: np.ndarray,
                     t: float, channels: tuple[str, ...]) -> dict[str, tuple]:
    """The closed-loop poles and the period [s] of each channel at ``t`` [s] of the
    vehicle whose mode frequencies and shapes are scaled by ``freq`` and ``shape`` (one
    per mode number), linearised again."""
    p, numbers = f9["p"], f9["numbers"]
    k = int(round(t / f9["fcp"].dt))
    x = np.concatenate([f9["nominal"].states[k], np.zeros(2 * p.n_modes)])
    u = f9["nominal"].commands[k]
    sos = f9["vehicle"].flight_computer(bending_filter).filter_sos
    f, s = np.asarray(freq)[numbers - 1], np.asarray(shape)[numbers - 1]
    dispersed = p._replace(mode_omega=p.mode_omega * f[None, :], **{
        name: getattr(p, name) * s[None, :, None]
        for name in ("phi_nozzle", "sigma_nozzle", "phi_sensor", "sigma_sensor")})
    model = linearize_point(dispersed, f9["fcp"].allocation, t, x, u, actuator=False)
    out = {}
    for ch in channels:
        plant = (pitch_channel if ch == "pitch" else yaw_channel)(model, f9["planes"])
        loop = FlightLoop(plant, f9["doc"], t, sos[SOS_ROW[ch]])
        out[ch] = (loop.closed_loop_poles(), loop.T)
    return out


@pytest.mark.parametrize("bending_filter", ["notch", "elliptic"])
def test_linear_threshold_holds_on_both_sides_in_an_independent_loop(falcon9,
                                                                     bending_filter) -> None:
    """At flexlv's linear threshold every corner is stable at every time checked; one
    bracket above (0.25 %), a corner is unstable at the critical time. Measured here:
    notch 4.45 % / 4.69 % (worst growth -7e-6 / +1.4e-2 1/s at 165 s, yaw), elliptic
    30.9 % / 31.2 % (-8e-6 / +7.7e-4 1/s at 165 s, pitch): the unstable side grows at 8
    to 145 times the neutral tolerance, the stable side decays (a drift root at the end
    of the burn, |z| - 1 = -7e-8 per 10-ms step)."""
    f9 = falcon9
    res = linear_robustness_threshold(f9["vehicle"], bending_filter, linearization=f9["lin"])
    below, above = res.threshold_fraction, res.first_unstable_fraction
    assert 0.0 < below < above <= below + res.tolerance + 1e-12
    for t in sorted({*CHECK_TIMES, res.critical_time_s}):
        growth = _corner_growth(f9, bending_filter, below, t, ("pitch", "yaw"))
        assert max(growth.values()) < NEUTRAL_RATE_PER_S, (bending_filter, below, t, growth)
    growth = _corner_growth(f9, bending_filter, above, res.critical_time_s,
                            (res.critical_channel,))
    assert growth[res.critical_channel] > NEUTRAL_RATE_PER_S, (bending_filter, above, growth)


def test_linear_surrogate_rates_match_the_independent_loop(falcon9) -> None:
    """The surrogate that guides the worst-case search and the subset levels
    (``LinearSurrogate``: the screen's rescaled nominal models) gives, at a point of the
    box (mode 1 +5 % in frequency, beyond the notch's linear threshold, mode 2 -3 %, shapes
    +4 / -2 %), the same largest oscillatory growth rate at every time checked as the
    dispersed vehicle linearised again and closed by the test's own loop. Measured: equal
    to 1e-8 1/s at every time (the rates are -0.4 to +0.03 1/s)."""
    f9 = falcon9
    spec = CampaignSpec(vehicle=f9["vehicle"], bending_filter="notch", runs=1, seed=0,
                        dispersions=paper_dispersions(0.05))
    sur = linear_surrogate(spec, linearization=f9["lin"])
    values = {"mode1_frequency_rel": 0.05, "mode2_frequency_rel": -0.03,
              "mode1_shape_rel": 0.04, "mode2_shape_rel": -0.02}
    assert set(sur.columns) == set(values)
    history = sur.growth_rate_history(list(values), np.array([list(values.values())]))[0]
    times = np.asarray(f9["lin"].times, float)
    assert sur.nominal_rate_per_s < 0.0 < float(history.max())
    for t in CHECK_TIMES:
        k = int(np.argmin(np.abs(times - t)))
        poles = _dispersed_poles(f9, "notch", np.array([1.05, 0.97]), np.array([1.04, 0.98]),
                                 float(times[k]), ("pitch", "yaw"))
        for c, ch in enumerate(("pitch", "yaw")):
            z, period = poles[ch]
            lam = np.log(z[np.abs(z) > 0.0]) / period
            oracle = float(lam.real[np.abs(lam.imag) >= sur.cutoff_rad_s].max())
            # 1e-6: a hundred times the measured difference (the linearisation's finite
            # differences), a thousandth of the smallest rate change the search climbs on
            assert history[c, k] == pytest.approx(oracle, abs=1e-6), (t, ch)


# regression: flexlv's nonlinear thresholds as test_verdicts.py records them (stable level,
# first unstable level; 16 corners + 8 random runs per level, seed 0; docs/decisions.md #29)
NONLINEAR_LEVELS = {"notch": (0.046875, 0.05625), "elliptic": (0.35625, 0.365625)}


def _oscillation(times: np.ndarray, errors_deg: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] and |pitch and yaw attitude error less its 1-s centred moving average|
    [deg] (the oscillation), a second cut off at each end (the average's edges)."""
    k = int(round(1.0 / (times[1] - times[0])))
    e = errors_deg[:, 1:3]
    smooth = np.stack([np.convolve(e[:, j], np.ones(k) / k, mode="same") for j in (0, 1)],
                      axis=1)
    return times[k:-k], np.abs(e - smooth)[k:-k]


def _envelope(oscillation: tuple[np.ndarray, np.ndarray], start: float, stop: float
              ) -> float:
    """Largest oscillation [deg] in ``start <= t < stop`` [s]."""
    t, osc = oscillation
    return float(osc[(t >= start) & (t < stop)].max())


@pytest.mark.regression
@pytest.mark.parametrize("bending_filter", ["notch", "elliptic"])
def test_nonlinear_threshold_holds_on_both_sides(falcon9, bending_filter) -> None:
    """Every run ok at the stable level; some run not ok at the first unstable level, and
    in its own history a limit cycle (late oscillation above 100 times the nominal
    flight's: notch corners, 0.23 deg against 1e-4 deg at 4.5 Hz) or a divergence (the
    oscillation's 5-s envelope growing more than tenfold over the last 15 s: the elliptic's
    corner 6, 8e-6 -> 1.5e-4 deg from 145 to 160 s); the same runs one level down do
    neither (the notch's corners oscillate at 5e-5 deg there, 12 times the nominal
    flight's: a stable corner near the edge of the notch is less damped, not cycling)."""
    vehicle = falcon9["vehicle"]
    verdicts, histories = {}, {}
    for level in NONLINEAR_LEVELS[bending_filter]:
        spec = CampaignSpec(vehicle=vehicle, bending_filter=bending_filter, runs=16 + 8,
                            seed=0, dispersions=paper_dispersions(level))
        records = run_campaign(spec, workers=2, check_step=False).records
        verdicts[level] = {r["index"]: r["status"] for r in records}
        histories[level] = spec
    below, above = NONLINEAR_LEVELS[bending_filter]
    assert set(verdicts[below].values()) == {"ok"}, verdicts[below]
    failing = sorted(i for i, s in verdicts[above].items() if s != "ok")
    assert failing, verdicts[above]
    nominal_spec = CampaignSpec(vehicle=vehicle, bending_filter=bending_filter, runs=1,
                                seed=0, dispersions=paper_dispersions(0.0))
    late0 = _envelope(_oscillation(*error_history(nominal_spec, 0)), 140.0, 160.0)

    def judged_unstable(spec: CampaignSpec, index: int) -> bool:
        osc = _oscillation(*error_history(spec, index))
        limit_cycle = _envelope(osc, 140.0, 160.0) > 100.0 * late0
        diverging = _envelope(osc, 155.0, 160.0) > 10.0 * _envelope(osc, 140.0, 145.0)
        return limit_cycle or diverging

    for i in failing[:2]:
        assert judged_unstable(histories[above], i), (bending_filter, above, i)
        assert not judged_unstable(histories[below], i), (bending_filter, below, i)
