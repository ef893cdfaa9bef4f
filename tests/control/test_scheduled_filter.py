"""Scheduled bending filters (issue 29 item 3, docs/decisions.md #90): the knots' discrete
sections blended linearly in time by the compiled flight computer, the same coefficients
judged by the requirement table and the batched loops, stability kept between stable
knots (the stability triangle is convex), and the vehicle file's scheduled notch validated
field by field.

Vehicle: tests/data/falcon9_fuel_modes.toml, Falcon 9 with its first mode moving from
22.6 rad/s at lift-off to 35.7 rad/s at burnout, and the paper's notch scheduled on it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import flexlv
from flexlv.campaigns.dispersed_loops import sub_stack
from flexlv.control.batched_loops import (
    closed_loop_eigenvalues,
    closed_loop_matrices,
    sections_state_space,
    stack_loops,
)
from flexlv.control.loops import (
    digital_filter,
    flight_loop_elements,
    open_loop,
    pitch_gain_table,
)
from flexlv.control.requirements import LoopSet, filter_response, flown_sections
from flexlv.core.flight_computer import filter_sos_at, flight_computer_step
from flexlv.core.interpolation import grid_index
from flexlv.errors import VehicleFileError
from flexlv.model.filters import multi_notch
from flexlv.model.loop_probes import delayed_commands
from flexlv.model.scheduled_filters import (
    ScheduledFilter,
    flight_computer_grid_index,
    interpolated_sections,
    scheduled_filter,
    scheduled_notch,
    section_stable,
)

DATA = Path(__file__).resolve().parents[1] / "data"
VEHICLE = DATA / "falcon9_fuel_modes.toml"
#: Judged times: lift-off, between knots, on a knot, max q, past the last knot's hold.
TIMES = (1.0, 30.0, 82.5, 69.0, 150.0)


@pytest.fixture(scope="module")
def vehicle() -> flexlv.Vehicle:
    return flexlv.prepare_vehicle(VEHICLE)


@pytest.fixture(scope="module")
def lin(vehicle: flexlv.Vehicle):  # noqa: ANN201
    return flexlv.linearize_trajectory(vehicle, np.array(sorted(TIMES)))


def test_declared_schedule_builds_the_flight_computer_table(vehicle: flexlv.Vehicle) -> None:
    f = vehicle.filter("scheduled_notch")
    assert isinstance(f, ScheduledFilter)
    assert f.times_s == (0.0, 41.25, 82.5, 123.75, 165.0)
    fcp = vehicle.flight_computer(f)
    assert fcp.n_filter_knots == 5
    assert fcp.filter_sos_table.shape == (5, 3, 2, 6)
    # each knot is the fixed notch of its centres, discretised as a fixed filter is
    for k, centres in enumerate(vehicle.file.filters[0].centers_rad_s):
        sos = multi_notch(centres, 42.9, 1.4).discrete_sos(fcp.dt)
        np.testing.assert_array_equal(np.sort(fcp.filter_sos_table[k, 1], axis=0),
                                      np.sort(sos / sos[:, 3:4], axis=0))
    # a fixed filter's record is not scheduled, and the defaults say so
    assert vehicle.flight_computer("notch").n_filter_knots == 0
    assert vehicle.flight_computer("notch").filter_sos_table.shape[0] == 0


def test_plain_data_round_trip(vehicle: flexlv.Vehicle) -> None:
    """A campaign hands its filter to its workers as plain data: it must come back
    scheduled, with the same table."""
    f = vehicle.filter("scheduled_notch")
    back = flexlv.BendingFilter.from_dict(json.loads(json.dumps(f.to_dict())))
    assert isinstance(back, ScheduledFilter) and back == f
    np.testing.assert_array_equal(back.discrete_table(0.01), f.discrete_table(0.01))


def test_grid_index_twin_is_the_compiled_one() -> None:
    times = np.array([0.0, 41.25, 82.5, 123.75, 165.0])
    rng = np.random.default_rng(3)
    for t in np.concatenate([times, rng.uniform(-10.0, 180.0, 200), [1e-300, 164.99999]]):
        assert flight_computer_grid_index(times, float(t)) == grid_index(times, float(t))


def test_flown_coefficients_are_the_judged_ones(vehicle: flexlv.Vehicle) -> None:
    """The compiled flight computer's coefficients at t equal those the requirement table
    judges and those the batched loops close, to the bit (the brief asks 1e-15; the same
    floating-point operations give equality)."""
    f = vehicle.filter("scheduled_notch")
    fcp = vehicle.flight_computer(f)
    rng = np.random.default_rng(5)
    for t in (*TIMES, 0.0, 41.25, -1.0, 200.0, *rng.uniform(0.0, 165.0, 20)):
        flown = filter_sos_at(float(t), fcp)
        np.testing.assert_array_equal(flown[1], flown_sections(f, fcp.dt, float(t)))
        np.testing.assert_array_equal(flown[2], f.sos_at(float(t), fcp.dt))
        np.testing.assert_array_equal(flown[0], np.tile([1.0, 0, 0, 1.0, 0, 0], (2, 1)))
        np.testing.assert_array_equal(flown[1], f.filter_at(float(t), fcp.dt).discrete_sos(
            fcp.dt))


def test_the_step_flies_filter_sos_at(vehicle: flexlv.Vehicle) -> None:
    """One flight-computer cycle with the scheduled record equals the cycle with a fixed
    record holding ``filter_sos_at(t)``: the step and its mirror run the same sections."""
    fcp = vehicle.flight_computer("scheduled_notch")
    rng = np.random.default_rng(7)
    for t in (0.5, 30.0, 82.5, 100.3, 170.0):
        z = rng.normal(size=6 + 3 * 2 * 2)
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        w = rng.normal(size=3)
        fixed = fcp._replace(n_filter_knots=0, filter_sos=filter_sos_at(t, fcp))
        for a, b in zip(flight_computer_step(t, q, w, z, fcp),
                        flight_computer_step(t, q, w, z, fixed), strict=True):
            np.testing.assert_array_equal(a, b)


def test_appended_sections_fly_after_the_schedule(vehicle: flexlv.Vehicle) -> None:
    """The loop probes' delay sections appended to ``filter_sos`` (time-domain margins) run
    after a scheduled filter's sections, fixed: ``filter_sos_at`` carries them, and the
    step flies what it says."""
    fcp = delayed_commands(vehicle.flight_computer("scheduled_notch"), 0.035)
    n = fcp.filter_sos_table.shape[2]
    assert fcp.filter_sos.shape[1] > n
    rng = np.random.default_rng(13)
    for t in (10.0, 90.0):
        at = filter_sos_at(t, fcp)
        np.testing.assert_array_equal(at[:, n:], fcp.filter_sos[:, n:])
        np.testing.assert_array_equal(at[1, :n], vehicle.filter("scheduled_notch").sos_at(
            t, fcp.dt))
        z = rng.normal(size=6 + 3 * 2 * fcp.filter_sos.shape[1])
        q = np.array([1.0, 0.0, 0.0, 0.0])
        w = rng.normal(size=3)
        fixed = fcp._replace(n_filter_knots=0, filter_sos=at)
        for a, b in zip(flight_computer_step(t, q, w, z, fcp),
                        flight_computer_step(t, q, w, z, fixed), strict=True):
            np.testing.assert_array_equal(a, b)


def test_constant_schedule_flies_the_fixed_filter_bit_for_bit() -> None:
    """Knots all equal to the fixed notch: ``c + w (c - c) = c`` exactly, so the flight's
    histories equal the fixed filter's to the bit (the scheduled path of the compiled
    loop runs, with nothing to blend)."""
    v = flexlv.prepare_vehicle("falcon9")
    notch = v.filter("notch")
    same = scheduled_filter("same", (0.0, 50.0, 120.0), (notch, notch, notch))
    assert v.flight_computer(same).n_filter_knots == 3
    opts = dict(t_final=20.0)
    a = flexlv.simulate(v, flexlv.SimulationOptions(bending_filter=notch, **opts))
    b = flexlv.simulate(v, flexlv.SimulationOptions(bending_filter=same, **opts))
    for k in ("times", "states", "commands", "virtual", "errors", "measured"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))


def test_table_judges_each_time_with_its_sections(vehicle: flexlv.Vehicle, lin) -> None:
    """The requirement table of the scheduled notch at each judged time equals that of the
    fixed filter whose sections are the ones flown then (the same loop, built two ways);
    and a schedule of equal knots judges as the fixed notch does."""
    f = vehicle.filter("scheduled_notch")
    loops = LoopSet(vehicle, lin)
    dt = loops.dt
    for _ch, j, _c, pr in loops.plants:
        t = float(loops.times[j])
        fixed = _fixed_sections(f.sos_at(t, dt))
        w = pr.omega_rad_s
        np.testing.assert_array_equal(filter_response(f, dt, w, t),
                                      filter_response(fixed, dt, w, t))
    for j, t in enumerate(loops.times):
        one = loops.subset([j])
        fixed = _fixed_sections(f.sos_at(float(t), dt))
        assert one.table(f).to_dict() == one.table(fixed).to_dict()
    notch = vehicle.filter("notch")
    same = scheduled_filter("same", (0.0, 165.0), (notch, notch))
    assert loops.table(same).to_dict() == loops.table(notch).to_dict()


def test_loops_at_each_time_fly_that_times_sections(vehicle: flexlv.Vehicle, lin) -> None:
    """``analyze``'s loops: a controller built at the design time closes each model with
    the sections flown at the model's time (the same loop as with those sections fixed,
    matrix for matrix), with or without a gain schedule; the paper's continuous
    convention with their inverse-Tustin image."""
    import dataclasses

    from flexlv.control.loops import LoopElements, closed_loop, vehicle_channel_controller

    f = vehicle.filter("scheduled_notch")
    el = flight_loop_elements(vehicle.file)
    dt = el.sample_time_s
    ctrl = vehicle_channel_controller(vehicle.file, "pitch", f, lin.design_time)
    for m in lin.pitch:
        fixed = dataclasses.replace(ctrl, bending_filter=_fixed_sections(
            f.sos_at(float(m.t), dt)))
        for build in (open_loop, closed_loop):
            a, b = build(m, ctrl, el), build(m, fixed, el)
            for x, y in zip((a.A, a.B, a.C, a.D), (b.A, b.B, b.C, b.D), strict=True):
                np.testing.assert_array_equal(x, y)
        image = f.filter_at(float(m.t), dt)
        a = open_loop(m, ctrl, LoopElements())
        b = open_loop(m, dataclasses.replace(ctrl, bending_filter=image), LoopElements())
        np.testing.assert_array_equal(a.A, b.A)


def _fixed_sections(sos: np.ndarray) -> flexlv.BendingFilter:
    """A fixed filter whose discrete sections are ``sos`` (any period)."""

    class Fixed(flexlv.BendingFilter):
        def discrete_sos(self, dt_s: float) -> np.ndarray:
            return sos

    return Fixed("fixed", (1.0,), (1.0,))


def test_batched_loops_close_each_time_with_its_sections(vehicle: flexlv.Vehicle,
                                                         lin) -> None:
    """The stacked closed loops of a scheduled filter (its sections per time) have, at each
    time, the eigenvalues of the loop closed with that time's sections as a fixed filter;
    the flight computer's direct-form state space has the python-control realisation's
    poles and response."""
    f = vehicle.filter("scheduled_notch")
    el = flight_loop_elements(vehicle.file)
    dt = el.sample_time_s
    models = lin.pitch
    gains = pitch_gain_table(vehicle.file, "none", lin.times)
    z = closed_loop_eigenvalues(models, f, el, gains)[0]
    for j, m in enumerate(models):
        fixed = _fixed_sections(f.sos_at(float(m.t), dt))
        zj = closed_loop_eigenvalues([m], fixed, el, gains[j:j + 1])[0, 0]
        # the same matrix from two realisations of the filter: eigenvalues to rounding
        # (|z| <= 1.1, a few hundred flops each: 1e-9 leaves room for the conditioning of
        # the plant's lightly damped modes)
        np.testing.assert_allclose(np.sort_complex(z[j]), np.sort_complex(zj), atol=1e-9)
        A, B, C, D = sections_state_space(f.sos_at(float(m.t), dt))
        F = digital_filter(fixed, dt)
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A)),
                                   np.sort_complex(np.linalg.eigvals(F.A)), atol=1e-12)
        zz = np.exp(1j * 25.0 * dt)
        h = (C @ np.linalg.solve(zz * np.eye(A.shape[0]) - A, B) + D)[0, 0]
        np.testing.assert_allclose(h, filter_response(fixed, dt, np.array([25.0]))[0],
                                   rtol=1e-12)
    st = stack_loops(models, el, gains, f)
    assert st.filt[0].shape == (len(models), 4, 4)
    # the screen's subset of times keeps each time's sections with its plant: the subset's
    # closed loops are the whole stack's at those times, to the bit
    idx = np.array([0, 2, 4])
    part = sub_stack(st, idx)
    np.testing.assert_array_equal(closed_loop_matrices(part, part.A, part.B, part.C),
                                  closed_loop_matrices(st, st.A, st.B, st.C)[idx])


def test_interpolated_stable_sections_stay_stable() -> None:
    """The stable second-order denominators form the triangle |a2| < 1, |a1| < 1 + a2, a
    convex set: any blend of two stable sections is stable. Checked on random pairs
    against the roots themselves, and on the scheduled notch along the whole flight."""
    rng = np.random.default_rng(11)

    def stable_section() -> np.ndarray:
        r, th = rng.uniform(0.0, 0.999), rng.uniform(0.0, np.pi)  # a stable pole pair
        return np.array([1.0, 0.3, 0.2, 1.0, -2 * r * np.cos(th), r * r])

    for _ in range(500):
        a, b = stable_section(), stable_section()
        w = rng.uniform()
        blend = a + w * (b - a)
        assert section_stable(blend)
        assert np.all(np.abs(np.roots(blend[3:])) < 1.0)
    # and the triangle test is the roots' verdict on sections of every kind
    for _ in range(500):
        sec = np.array([1.0, 0.0, 0.0, 1.0, *rng.uniform(-2.5, 2.5, 2)])
        assert bool(section_stable(sec)) == bool(np.all(np.abs(np.roots(sec[3:])) < 1.0))
    f = scheduled_notch((0.0, 60.0, 165.0), [[22.6, 66.6], [27.0, 72.6], [35.7, 139.4]],
                        [30.0, 20.0], [1.0, 0.6])
    table = f.discrete_table(0.01)
    for t in np.linspace(-5.0, 170.0, 351):
        assert np.all(section_stable(interpolated_sections(table, np.asarray(f.times_s), t)))


def test_sections_follow_their_notch_across_knots() -> None:
    """Knots whose sections ``scipy.signal.zpk2sos`` orders differently (found by a search:
    two wide notches moving up) are matched to the previous knot's by pole frequency:
    each row of the table follows one notch (the notches keep their order)."""
    centres, widths, dt = [[103.5, 144.2], [159.5, 201.6]], [1.61, 1.5], 0.01

    def rank(sos: np.ndarray) -> list[int]:
        w = [np.abs(np.log(np.roots(r[3:]))).max() / dt for r in sos]
        return list(np.argsort(w))

    raw = [rank(multi_notch(c, 20.0, widths).discrete_sos(dt)) for c in centres]
    assert raw[0] != raw[1]  # scipy's order flips between the knots
    table = scheduled_notch((0.0, 100.0), centres, 20.0, widths).discrete_table(dt)
    assert rank(table[0]) == rank(table[1])


_GOOD = """
[[filters]]
name = "sn"
kind = "notch"
schedule_time_s = [0.0, 80.0, 165.0]
centers_rad_s = [[22.6, 66.6], [27.0, 72.6], [35.7, 139.4]]
depth_db = 30.0
width = 1.0
"""


@pytest.mark.parametrize("change, field, message", [
    ('kind = "notch"', "filters[0].schedule_time_s", None),
    ("schedule_time_s = [0.0, 80.0, 80.0]", "filters[0].schedule_time_s",
     "strictly increasing"),
    ("centers_rad_s = [[22.6, 66.6], [27.0, 72.6]]", "filters[0].centers_rad_s",
     "one list of centres per knot"),
    ("centers_rad_s = [[22.6, 66.6], [27.0], [35.7, 139.4]]", "filters[0].centers_rad_s",
     "as many centres"),
    ("centers_rad_s = [[22.6, 66.6], [27.0, 72.6], [35.7, 400.0]]",
     "filters[0].centers_rad_s", "Nyquist"),
    ("schedule_time_s = [0.0]", "filters[0].schedule_time_s", None),
])
def test_bad_schedules_are_refused_by_field(tmp_path: Path, change: str, field: str,
                                            message: str | None) -> None:
    key = change.split(" = ")[0]
    if key == "kind":
        text = _GOOD.replace('kind = "notch"', 'kind = "butterworth"\norder = 2\n'
                             'cutoff_rad_s = 10.0').replace("depth_db = 30.0\n", "").replace(
            "width = 1.0\n", "").replace(
            "centers_rad_s = [[22.6, 66.6], [27.0, 72.6], [35.7, 139.4]]\n", "")
        message = "kind = 'notch'"
    else:
        text = "\n".join(change if line.startswith(key + " =") else line
                         for line in _GOOD.splitlines())
    path = tmp_path / "v.toml"
    path.write_text('extends = "falcon9"\n' + text)
    with pytest.raises(VehicleFileError) as info:
        flexlv.prepare_vehicle(path)
    assert field in str(info.value) and str(path) in str(info.value)
    if message:
        assert message in str(info.value)


def test_flat_centres_with_a_schedule_and_nested_without_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "v.toml"
    path.write_text('extends = "falcon9"\n' + _GOOD.replace(
        "schedule_time_s = [0.0, 80.0, 165.0]\n", ""))
    with pytest.raises(VehicleFileError, match="needs schedule_time_s"):
        flexlv.prepare_vehicle(path)
    path.write_text('extends = "falcon9"\n' + _GOOD.replace(
        "[[22.6, 66.6], [27.0, 72.6], [35.7, 139.4]]", "[22.6, 66.6]"))
    with pytest.raises(VehicleFileError, match="one list of centres per knot"):
        flexlv.prepare_vehicle(path)
