"""The requirements' dispersion set beyond the modal box (flexlv.control.requirement_dispersions,
issue 29 item 1, docs/decisions.md #93): a modal-damping and servo corner judged by the
batched path against python-control's loop of a vehicle record re-linearised with that
damping and a servo of that frequency; a plant-dispersion corner's table against a
LoopSet built by hand from the vehicle a campaign would fly for that corner; the scaling
against the campaign's ``apply_factors``; bad fields refused by name. Falcon 9 at three
judged times only (the suite's time budget)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import flexlv
from cli_helpers import run_in_process
from flexlv.campaigns.factors import Factor, apply_factors
from flexlv.control.batched_loops import eigenvalues_of_stack, stack_loops
from flexlv.control.loops import flight_loop_elements, open_loop, vehicle_pitch_controller
from flexlv.control.margins import loop_margins
from flexlv.control.requirement_dispersions import (
    DispersedVehicle,
    corner_elements,
    corner_linearization,
    dispersed_plant,
    plant_corners,
)
from flexlv.control.requirements import (
    LoopSet,
    PlantDispersion,
    Requirements,
    load_requirements,
    loop_response,
)
from flexlv.errors import ArgumentError, RequirementsFileError

TIMES = np.array([1.0, 71.0, 121.0])
# judged at every one of TIMES (qbar at lift-off is below 10 % of its maximum)
EVERY_TIME = {"qbar_fraction": 0.0}


@pytest.fixture(scope="module")
def falcon9():  # noqa: ANN201
    v = flexlv.prepare_vehicle("falcon9")
    return v, flexlv.linearize_trajectory(v, TIMES)


def test_damping_and_servo_corner_equals_python_control(falcon9) -> None:
    """Corner "mode damping +50 %, actuator frequency -20 %" of the batched path against
    an independent loop: the vehicle record's ``mode_zeta`` scaled and linearised again
    (not the stacked matrices' ``-2 zeta omega`` entry scaled), python-control's
    discrete loop (``open_loop``) around it with the servo's frequency scaled, its
    margins by grid + brentq (``loop_margins``) and its closed-loop poles."""
    v, lin = falcon9
    req = Requirements(**EVERY_TIME, channels=("pitch",), mode_damping_dispersion=0.5,
                       actuator_frequency_dispersion=0.2)
    loops = LoopSet(v, lin, req)
    labels = loops.corners.labels
    assert len(labels) == 1 + 4  # nominal and the 2^2 corners of two parameters
    k = labels.index("mode damping +50 %, actuator frequency -20 %")
    bf = v.filter("elliptic")
    # the independent plant: the damping on the vehicle record, linearised again (the
    # rigid trajectory does not depend on the modes' damping)
    p = v.params
    damped = dataclasses.replace(v, params=p._replace(mode_zeta=p.mode_zeta * 1.5))
    ref_lin = flexlv.linearize_trajectory(damped, TIMES)
    el = corner_elements(flight_loop_elements(v.file), (0.8, 1.0))
    assert el.actuator_wn_rad_s == pytest.approx(0.8 * v.file.actuator.natural_frequency_rad_s)
    figures = {t: fig for t, ch, c, fig in loops.loop_figures(bf) if c == k - 1}
    gains = loops.gains()
    for j, t in enumerate(loops.times):
        model = ref_lin.pitch[j]
        ctrl = vehicle_pitch_controller(v.file, bf, float(t))
        L = open_loop(model, ctrl, el)
        pr = next(pr for ch, jj, c, pr in loops.plants if jj == j and c == k)
        fast = loop_response(pr, bf, *gains[j], loops.dt)
        # the same loop: responses to rounding (the dispersed entry and the re-linearised
        # one differ in the last bits only; the lightly damped peaks amplify that by 1/zeta)
        ref = np.asarray(L(np.exp(1j * pr.omega_rad_s * loops.dt)))
        np.testing.assert_allclose(fast, ref, rtol=1e-8)
        m = loop_margins(L)
        band = pr.bending_rad_s

        def rigid(w: float) -> bool:
            return not np.any((w >= 0.8 * band) & (w <= 1.25 * band))  # noqa: B023

        fig = figures[float(t)]
        gms = [g.db for g in m.gain_margins if rigid(g.rad_s)]
        pms = [abs(q.deg) for q in m.phase_margins if rigid(q.rad_s)]
        # crossings interpolated on the dense grid vs polished by brentq: 0.01 dB / deg
        # (as tests/control/test_requirements.py)
        assert fig.gain_increase_db == pytest.approx(
            min([g for g in gms if g > 0], default=np.inf), abs=0.01)
        assert fig.phase_margin_deg == pytest.approx(min(pms, default=np.inf), abs=0.01)
    # stability of that corner: the batched eigenvalues (damping scale on the stack, the
    # stack built with the corner's servo) against python-control's closed-loop poles
    import control

    st = stack_loops(loops.models["pitch"], el, gains, bf)
    n = loops.omega_scale.shape[1]
    z = eigenvalues_of_stack(st, np.ones((1, n)), np.ones((1, n)), np.array([1.5]))[0]
    for j, t in enumerate(loops.times):
        L = open_loop(ref_lin.pitch[j], vehicle_pitch_controller(v.file, bf, float(t)), el)
        poles = control.poles(control.feedback(L, 1))
        # spectral radii of two realisations of one loop: eigenvalues of a well-separated
        # spectrum agree to ~1e-12; 1e-9 leaves room for the minimal realisation's rounding
        assert np.max(np.abs(z[j])) == pytest.approx(np.max(np.abs(poles)), abs=1e-9)
    assert loops.table(bf).stable


def test_dispersed_plant_is_the_campaigns_apply_factors(falcon9) -> None:
    """The five plant dispersions scale the record exactly as a campaign's run does."""
    v, _ = falcon9
    values = {"normal_force": 0.2, "center_of_pressure_m": -0.4, "cg_m": 0.3,
              "inertia": -0.1, "thrust": 0.05}
    for rigid in (False, True):
        p = v.plant(rigid=rigid)
        ours = dispersed_plant(p, values)
        theirs = apply_factors(p, {Factor(k, 0, k): d for k, d in values.items()})
        for name in ("aero_cn", "aero_xcp", "xcg_nodes", "inertia_nodes", "thrust_vac",
                     "exit_area", "aero_ca", "mode_omega", "mode_zeta", "act_wn"):
            np.testing.assert_array_equal(getattr(ours, name), getattr(theirs, name))


def test_plant_corner_table_equals_a_loopset_built_by_hand(falcon9) -> None:
    """Normal force +-20 % and CG +-0.3 m: each corner's vehicle flown and linearised
    again; corner "normal force -20 %, CG +0.3 m" against a LoopSet of that vehicle
    built by hand (its record from the campaign's apply_factors), and the requirement
    table's rows the worst over the nominal and the four corners, the corner named."""
    v, lin = falcon9
    disp = {"normal_force": 0.2, "cg_m": 0.3}
    req = Requirements(**EVERY_TIME, plant_dispersion=PlantDispersion(**disp))
    loops = LoopSet(v, lin, req)
    assert [label for label, _ in loops.plant_sets] == [
        "normal force +20 %, CG +0.3 m", "normal force +20 %, CG -0.3 m",
        "normal force -20 %, CG +0.3 m", "normal force -20 %, CG -0.3 m"]
    factors = {"normal_force": -0.2, "cg_m": 0.3}
    cf = {Factor(k, 0, k): d for k, d in factors.items()}
    hand = DispersedVehicle(**{f.name: getattr(v, f.name) for f in dataclasses.fields(v)
                               if f.name != "params"},
                            params=apply_factors(v.params, cf),
                            plant_factors=tuple(factors.items()))
    # the rigid trajectory is flown on the dispersed record (what linearize reads)
    rigid = hand.plant(rigid=True)
    np.testing.assert_array_equal(rigid.aero_cn, apply_factors(v.plant(rigid=True), cf).aero_cn)
    assert rigid.n_modes == 0
    hand_lin = flexlv.linearize_trajectory(hand, TIMES)
    assert not np.allclose(hand_lin.qbar, lin.qbar, rtol=1e-6)  # another trajectory
    by_hand = LoopSet(hand, hand_lin, Requirements(**EVERY_TIME))
    corner = dict(loops.plant_sets)["normal force -20 %, CG +0.3 m"]
    bf = v.filter("elliptic")
    # the same matrices, the same computation: equal to the bit
    assert corner.table(bf).to_dict() == by_hand.table(bf).to_dict()
    nominal = LoopSet(v, lin, Requirements(**EVERY_TIME)).table(bf)
    tables = [("nominal", nominal)] + [(label, ls.table(bf)) for label, ls in loops.plant_sets]
    table = loops.table(bf)
    for row in table.rows:
        values = {label: next(r for r in t.rows if r.name == row.name).worst
                  for label, t in tables}
        worst = min(values.values()) if row.sense == ">=" else max(values.values())
        assert row.worst == worst
        assert values[row.corner_label] == worst
        assert row.corner == [label for label, _ in tables].index(row.corner_label) - 1
    assert table.stable == all(t.stable for _, t in tables)
    # the corners' trajectories differ: at least one row's worst is not the nominal's
    assert any(r.corner_label != "nominal" for r in table.rows)


def test_no_new_field_leaves_the_table_and_its_record_as_before(falcon9) -> None:
    """Requirements without the new fields: no corner label, no new key in the record."""
    v, lin = falcon9
    req = Requirements(**EVERY_TIME)
    assert set(req.model_dump(mode="json")) == set(Requirements.model_fields) - {
        "mode_damping_dispersion", "actuator_frequency_dispersion",
        "actuator_damping_dispersion", "plant_dispersion"}
    loops = LoopSet(v, lin, req)
    assert loops.corners is None and loops.plant_sets == []
    for row in loops.table(v.filter("notch")).to_dict()["rows"]:
        assert "corner_label" not in row and row["corner"] == -1


def test_bad_dispersion_fields_are_refused_by_name(tmp_path: Path, falcon9) -> None:
    good = tmp_path / "r.toml"
    good.write_text("[requirements]\nactuator_frequency_dispersion = 0.2\n"
                    "[requirements.plant_dispersion]\nnormal_force = 0.2\ncg_m = 0.3\n")
    req = load_requirements(good)
    assert req.plant_dispersion.dispersed() == (("normal_force", 0.2), ("cg_m", 0.3))
    for text, field in (("[requirements.plant_dispersion]\ncg = 0.3\n",
                         "plant_dispersion.cg"),
                        ("[requirements.plant_dispersion]\nthrust = -0.05\n",
                         "plant_dispersion.thrust"),
                        ("[requirements]\nmode_damping_dispersion = 1.5\n",
                         "mode_damping_dispersion")):
        bad = tmp_path / "bad.toml"
        bad.write_text(text)
        with pytest.raises(RequirementsFileError, match=field.replace(".", r"\.")) as exc:
            load_requirements(bad)
        assert str(bad) in str(exc.value)
    # on the command line: one message naming the file and the field, exit status 2
    code, _, err = run_in_process("analyze", "--vehicle", "falcon9", "--requirements",
                                  str(bad), "--out", str(tmp_path / "a"))
    assert code == 2 and "mode_damping_dispersion" in err and str(bad) in err
    # more than 2^8 corners: the modal box of two mode numbers is 4 parameters, with 5
    # more the 9th is named
    v, lin = falcon9
    many = Requirements(modal_dispersion=0.1, mode_damping_dispersion=0.1,
                        actuator_frequency_dispersion=0.1, actuator_damping_dispersion=0.1,
                        plant_dispersion=PlantDispersion(normal_force=0.1, thrust=0.05))
    with pytest.raises(ArgumentError, match=r"2\^9 corners.*plant_dispersion\.thrust"):
        LoopSet(v, lin, many)
    corners = plant_corners(v, PlantDispersion(thrust=0.05))
    assert [label for label, _ in corners] == ["thrust +5 %", "thrust -5 %"]
    # a corner whose flight cannot be linearised at the judged times is named
    with pytest.raises(ArgumentError, match=r"corner 'thrust \+5 %'"):
        corner_linearization(*corners[0], np.array([1.0, 1.0e4]))


def test_design_builds_the_corner_loops_once(falcon9, monkeypatch) -> None:
    """``flexlv design`` with a plant dispersion: each corner's vehicle is linearised once,
    before the search (not per candidate), and the tables it reports name the corners."""
    import flexlv.control.requirement_dispersions as requirements_module
    from flexlv.studies.design import design_filter

    v, lin = falcon9
    calls: list[float] = []
    real = requirements_module.linearize_trajectory

    def counting(vehicle, times):  # noqa: ANN001, ANN202
        calls.append(float(times[0]))
        return real(vehicle, times)

    monkeypatch.setattr(requirements_module, "linearize_trajectory", counting)
    req = Requirements(**EVERY_TIME, channels=("pitch",),
                       plant_dispersion=PlantDispersion(thrust=0.05))
    res = design_filter(v, req, "elliptic", design_gains=False, maxiter=2, popsize=3,
                        search_stride=1, linearization=lin, fly_design=False)
    assert res.evaluations > 2 and len(calls) == 2  # the two corners, once
    labels = {r.corner_label for r in res.after.rows} | {r.corner_label for r in res.before.rows}
    assert labels <= {"nominal", "thrust +5 %", "thrust -5 %"} and labels != {"nominal"}
