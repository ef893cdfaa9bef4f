"""The time-varying certificate of Falcon 9's pitch loop (issue 34, Done-when item 2) on a
few seconds around the design point, where the rigid loop's margins are smallest:

* the loop with a gain factor on the actuator command is affine in the factor (checked at
  three factors) and its frozen-time gain margins, from the closed loop's eigenvalues,
  equal the Bode margins python-control's loop of the same frozen model gives (an
  independent method; 0.05 dB: the eigenvalue bisection's bracket is 0.001 dB and the
  Bode crossing is interpolated on a grid);
* the certificate holds every window, its rate cannot exceed the frozen-time rate (on a
  one-piece window the end conditions need ``A + alpha I`` Hurwitz) and, the loop varying
  slowly over a second, comes within 2 % of it (measured 0.4 %);
* the certified gain bounds cannot exceed the frozen-time margins over the same span (the
  same argument) and stay within 1 dB of them (measured: increase 0.0 dB below, reduction
  0.3 dB below at 69-70 s);
* a Lyapunov matrix that proves a window proves it again without a solve, and a matrix
  that is not positive definite proves nothing."""

from __future__ import annotations

import numpy as np
import pytest

import flexlv
from flexlv.control.loop_certificate import certify_loop, gain_family
from flexlv.control.loops import open_loop, pade_loop_elements, vehicle_pitch_controller
from flexlv.control.ltv_certificate import verify_lyapunov, window_holds
from flexlv.control.margins import loop_margins

TIMES = np.arange(66.0, 73.0)


@pytest.fixture(scope="module")
def falcon9():
    v = flexlv.prepare_vehicle("falcon9")
    return v, flexlv.linearize_trajectory(v, TIMES)


def test_gain_family_margins_equal_the_bode_margins_of_the_same_loop(falcon9) -> None:
    v, lin = falcon9
    family = gain_family(v, "elliptic", lin)  # raises unless affine at the factor 2
    up, down = family.frozen_margins_db()
    elements = pade_loop_elements(v.file)
    for i in (0, 3, 6):
        t = float(lin.times[i])
        m = loop_margins(open_loop(lin.pitch[i], vehicle_pitch_controller(
            v.file, v.filter("elliptic"), t), elements))
        # the rigid loop's two margins: the low-frequency reduction, the increase above
        bode = sorted((g.db for g in m.gain_margins if abs(g.db) < 30.0), key=abs)
        reduction = -min(g for g in bode if g < 0.0)
        increase = min(g for g in bode if g > 0.0)
        assert up[i] == pytest.approx(increase, abs=0.05)
        assert down[i] == pytest.approx(reduction, abs=0.05)


def test_pitch_loop_certificate_and_gain_bounds_around_the_design_point(falcon9) -> None:
    v, lin = falcon9
    r = certify_loop(v, "elliptic", lin, window_s=(68.0, 70.0), tolerance_db=0.25)
    ws = r.certificate.windows
    assert [(w.t0_s, w.t1_s) for w in ws] == [(68.0, 69.0), (69.0, 70.0)]
    assert r.certificate.certified
    for w in ws:
        frozen_rate = -w.frozen_max_real_per_s
        assert w.decay_rate_per_s <= frozen_rate * (1.0 + 1e-6)
        assert w.decay_rate_per_s == pytest.approx(frozen_rate, rel=0.02)
        assert w.contraction < 1.0
    for g in r.gain:
        assert g.certified_db is not None
        assert g.certified_db <= g.frozen_db + 1e-9
        assert g.certified_db >= g.frozen_db - 1.0
        assert g.failed_db is not None and g.failed_db - g.certified_db <= 0.25 + 1e-9
    # the frozen-time margins over the span are the loop's own at 68-70 s
    span = (r.times_s >= 68.0) & (r.times_s <= 70.0)
    by_direction = {g.direction: g for g in r.gain}
    assert by_direction["increase"].frozen_db == pytest.approx(
        r.frozen_increase_db[span].min())
    assert by_direction["reduction"].frozen_db == pytest.approx(
        r.frozen_reduction_db[span].min())
    record = r.to_dict()
    assert record["counts"] == {"certified": 2, "neutral": 0, "not certified": 0}
    assert r.summary()["chained_contraction"] < 1.0


def test_a_proof_is_reused_and_an_indefinite_matrix_proves_nothing(falcon9) -> None:
    v, lin = falcon9
    ltv = gain_family(v, "notch", lin).at(1.0).window(69.0, 70.0)
    ok, proof, solves = window_holds(ltv)
    assert ok and solves == 1
    again = window_holds(ltv, proof)
    assert again[0] and again[2] == 0
    flipped = [-P for P in proof]
    assert not verify_lyapunov(ltv, flipped).positive


def test_certify_command_writes_its_files_and_refuses_bad_input(tmp_path) -> None:
    import json

    from cli_helpers import run_in_process

    code, out, err = run_in_process("certify", "--filter", "notch", "--window", "69", "71",
                                    "--no-gain", "--workers", "1", "--out", str(tmp_path))
    assert code == 0, err
    assert "notch pitch (continuous loop), 69-71 s in 2 windows: 2 certified" in out
    record = json.loads((tmp_path / "certificate.json").read_text())
    assert [w["verdict"] for w in record["loops"][0]["windows"]] == ["certified"] * 2
    assert (tmp_path / "certificate.csv").read_text().count("\n") == 3
    assert (tmp_path / "certificate.png").stat().st_size > 0
    for args, message in ((("--axis", "roll"), "--axis roll"),
                          (("--loop", "discrete"), "--loop discrete")):
        code, _, err = run_in_process("certify", *args, "--out", str(tmp_path / "bad"),
                                      "--no-gain")
        assert code == 2 and message in err, err
