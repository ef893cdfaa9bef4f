"""Plot functions draw into the caller's axes or figure and return that figure.

Every public ``plot_*`` function of ``flexlv.plots`` takes ``ax=`` (one-axes figures) or
``fig=`` (grids of axes: an empty figure or subfigure), keyword only. Each is called here
once into the caller's axes or (sub)figure on small real inputs (a 3-s flight, two
linearisation times, the loop analysis at them, the modal and slosh analyses, a runs
table) and must return that figure, with lines or patches drawn in the caller's axes.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import matplotlib

matplotlib.use("Agg")  # a test may choose its backend; the package never does

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

import flexlv.plots  # noqa: E402
from flexlv.core.outputs import METRIC_NAMES  # noqa: E402


def _plot_functions() -> dict[str, object]:
    out = {}
    for info in pkgutil.iter_modules(flexlv.plots.__path__):
        module = importlib.import_module(f"flexlv.plots.{info.name}")
        for name, fn in inspect.getmembers(module, inspect.isfunction):
            if name.startswith("plot_") and fn.__module__ == module.__name__:
                out[f"{info.name}.{name}"] = fn
    return out


FUNCTIONS = _plot_functions()


@pytest.mark.parametrize("name", sorted(FUNCTIONS))
def test_every_plot_function_takes_ax_or_fig(name: str) -> None:
    params = inspect.signature(FUNCTIONS[name]).parameters
    kinds = [p for p in ("ax", "fig") if p in params]
    assert len(kinds) == 1, (name, list(params))
    p = params[kinds[0]]
    assert p.kind is inspect.Parameter.KEYWORD_ONLY and p.default is None, name


@pytest.fixture(scope="module")
def inputs() -> dict[str, object]:
    from flexlv.control.loop_analysis import analyze
    from flexlv.control.requirements import LoopSet, Requirements
    from flexlv.flight.simulate import SimulationOptions, simulate
    from flexlv.linear.linearize import linearize_trajectory
    from flexlv.linear.slosh import slosh_analysis
    from flexlv.model.modal import modal_analysis
    from flexlv.model.prepared import prepare_vehicle
    from flexlv.studies.design import LoopShapes, TradeoffPoint, margins_along
    from flexlv.studies.telemetry import compare_with_telemetry

    v = prepare_vehicle("falcon9")
    lin = linearize_trajectory(v, times=np.array([40.0, 71.0]))
    loops = [analyze(v, f, linearization=lin) for f in ("elliptic", "notch")]
    flight = simulate(v, SimulationOptions(t_final=3.0)).to_pandas()
    rng = np.random.default_rng(0)
    runs = pd.DataFrame({"index": range(8), "seed": range(8),
                         "status": ["ok"] * 6 + ["diverged"] * 2,
                         "freq_scale": rng.uniform(0.9, 1.1, 8),
                         "shape_scale": rng.uniform(0.9, 1.1, 8),
                         **{m: rng.uniform(0.0, 1.0, 8) for m in METRIC_NAMES}})
    times = np.linspace(0.0, 3.0, 31)
    req = Requirements(qbar_fraction=0.0)
    judged = LoopSet(v, lin, req)
    ell, notch = v.filter("elliptic"), v.filter("notch")
    w, l_ell, bend = judged.response(ell, 1)
    _, l_notch, _ = judged.response(notch, 1)
    design = {"along": (margins_along(judged, ell, judged.gains()),
                        margins_along(judged, notch, judged.gains()), req),
              "shapes": (LoopShapes(71.0, "pitch", w, l_ell, l_notch, bend), req),
              "front": ([TradeoffPoint(40.0, 0.3), TradeoffPoint(30.0, 0.44)], req,
                        (31.0, 0.42))}
    return {
        "design": design,
        "flight": flight, "lin": lin, "loops": loops, "modes": modal_analysis(v),
        "slosh": slosh_analysis(v, dt_s=20.0), "runs": runs,
        "envelope": (times, rng.normal(size=(4, times.shape[0], 3))),
        "ranking": [{"factor": "freq_scale", "ks_distance": 0.8, "spearman": 0.5},
                    {"factor": "shape_scale", "ks_distance": 0.2, "spearman": -0.1}],
        "levels": {"elliptic": [{"spread": 0.1, "stable": 8, "runs": 8},
                                {"spread": 0.4, "stable": 3, "runs": 8}]},
        "time_margins": _time_margins(),
        "telemetry": compare_with_telemetry(v),
        "certificate": _certificate(),
    }


def _certificate():  # noqa: ANN202
    """A loop certificate made by hand (no solve): three windows, one of each verdict."""
    import numpy as np

    from flexlv.control.loop_certificate import GainBound, LoopCertificate
    from flexlv.control.ltv_certificate import LTVCertificate, WindowCertificate

    ws = tuple(WindowCertificate(t, t + 1.0, verdict, rate, 0.99, 1e6, -rate - 1e-4, 1, 0.3,
                                 "optimal")
               for t, verdict, rate in ((68.0, "certified", 0.03), (69.0, "neutral", 0.0),
                                        (70.0, "not certified", -0.01)))
    gains = (GainBound("increase", 6.4, 6.5, (69.0, 70.0), 6.6, 69.0, 5, 7, 1.0),
             GainBound("reduction", 16.0, 16.1, (69.0, 70.0), 16.3, 69.0, 6, 9, 1.0))
    times = np.arange(68.0, 72.0)
    return LoopCertificate("falcon9", "elliptic", "pitch", "continuous", LTVCertificate(ws),
                           gains, times, np.full(4, 6.6), np.full(4, 16.3), 2.0)


def _time_margins():  # noqa: ANN202
    from flexlv.studies.time_margins import AxisMargins, Bisection, TimeDomainMargins

    fd = {"gain_increase_db": 6.5, "gain_reduction_db": 17.2, "delay_margin_s": 0.051}
    axes = tuple(AxisMargins(a, Bisection(6.4, 6.5, 11), Bisection(18.4, 18.5, 11),
                             Bisection(0.074, 0.076, 11), {}, fd) for a in ("pitch", "yaw"))
    return TimeDomainMargins("falcon9", "elliptic", (60.0, 80.0), axes, "ok", 67, 1.0)


def _call(name: str, fn, inputs: dict, **where):  # noqa: ANN001, ANN202
    d = inputs
    args = {
        "flight.plot_euler_angles": (d["flight"],),
        "flight.plot_controller_commands": (d["flight"],),
        "flight.plot_trajectory": (d["flight"],),
        "flight.plot_telemetry_comparison": (d["telemetry"],),
        "linear.plot_rigid_vs_flexible_bode": (d["lin"],),
        "linear.plot_poles_along_trajectory": (d["lin"],),
        "linear.plot_coefficients_along_trajectory": (d["lin"],),
        "linear.plot_slosh_along_flight": (d["slosh"],),
        "modes.plot_bending_shapes": (d["modes"],),
        "modes.plot_displacement_and_slope": (d["modes"],),
        "control.plot_step_comparison": (d["loops"],),
        "control.plot_loop_bode_comparison": (d["loops"],),
        "control.plot_nichols": (d["loops"],),
        "control.plot_margins_along_trajectory": (d["loops"],),
        "control.plot_nominal_flights": ({"elliptic": d["flight"]},),
        "campaign.plot_outcome_scatter": (d["runs"],),
        "campaign.plot_metric_histograms": (d["runs"],),
        "campaign.plot_error_envelope": d["envelope"],
        "campaign.plot_robustness_levels": (d["levels"],),
        "campaign.plot_sensitivity": (d["ranking"],),
        "campaign.plot_failure_boundary": (d["runs"], "freq_scale", "shape_scale"),
        "design.plot_margins_along": d["design"]["along"],
        "design.plot_design_loop_shapes": d["design"]["shapes"],
        "design.plot_tradeoff": d["design"]["front"],
        "control.plot_time_domain_margins": (d["time_margins"],),
        "campaign.plot_worst_case_search": ([0.2, 0.5, 0.4, 1.3], [0, 0, 1, 1], 0.6),
        "certificate.plot_certificates": ([d["certificate"]], {"elliptic pitch": (
            d["certificate"].times_s, d["certificate"].frozen_increase_db,
            d["certificate"].frozen_reduction_db)}),
    }
    if name not in args:
        pytest.skip(f"{name}: no input in this test yet")
    return fn(*args[name], **where)


def _drawn(ax) -> bool:  # noqa: ANN001
    return bool(ax.lines or ax.patches or ax.collections or ax.images)


@pytest.mark.parametrize("name", sorted(FUNCTIONS))
def test_plot_draws_into_the_callers_figure(name: str, inputs: dict) -> None:
    fn = FUNCTIONS[name]
    params = inspect.signature(fn).parameters
    outer = plt.figure(figsize=(12, 8))
    try:
        if "ax" in params:
            ax = outer.add_subplot(1, 2, 2)  # one axes of a larger figure
            fig = _call(name, fn, inputs, ax=ax)
            assert fig is outer
            assert _drawn(ax), name
        else:
            left, right = outer.subfigures(1, 2)  # the right half of a figure
            fig = _call(name, fn, inputs, fig=right)
            assert fig is right
            assert right.axes and not left.axes
            assert any(_drawn(a) for a in right.axes), name
        assert all(a.figure is outer or a.get_figure(root=True) is outer for a in outer.axes)
    finally:
        plt.close(outer)
