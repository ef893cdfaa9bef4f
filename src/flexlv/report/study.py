"""Files and ``report.html`` of a study (:func:`flexlv.studies.reproduce.reproduce_study`).

Every table and figure of the paper's study goes to its own file; ``report.html`` is one
self-contained page (figures embedded as PNG data) that sets each of the paper's numbers
beside flexlv's with the difference.
"""

from __future__ import annotations

import base64
import html
import platform
from pathlib import Path

import numpy as np
import pandas as pd

import flexlv
from flexlv import paper
from flexlv.campaigns.campaign import stable_error_histories
from flexlv.campaigns.store import write_runs_csv
from flexlv.control.loops import MARGIN_CONVENTIONS
from flexlv.interop.matlab import channel_signals
from flexlv.linear.calibration import rigid_pitch_point
from flexlv.linear.linearize import PAPER_TFFLEX_DEN, PAPER_TFFLEX_NUM, bending_modal_gains
from flexlv.model.build import calibration_factors
from flexlv.model.filters import elliptic_lowpass, paper_double_notch
from flexlv.plots.campaign import (
    plot_error_envelope,
    plot_metric_histograms,
    plot_outcome_scatter,
    plot_robustness_levels,
)
from flexlv.plots.certificate import plot_certificates
from flexlv.plots.control import (
    plot_loop_bode_comparison,
    plot_margins_along_trajectory,
    plot_nichols,
    plot_nominal_flights,
    plot_step_comparison,
)
from flexlv.plots.flight import (
    plot_controller_commands,
    plot_euler_angles,
    plot_telemetry_comparison,
    save_figure,
)
from flexlv.plots.linear import (
    plot_coefficients_along_trajectory,
    plot_poles_along_trajectory,
    plot_rigid_vs_flexible_bode,
)
from flexlv.plots.modes import plot_bending_shapes, plot_displacement_and_slope
from flexlv.report.couplings import couplings_html, write_coupling_figures
from flexlv.report.jsonfile import json_text
from flexlv.report.tables import RED, Html, cell
from flexlv.studies.reproduce import StudyResult
from flexlv.validation import checked_arguments

# ------------------------------------------------------------------------------------------
# Formatting
# ------------------------------------------------------------------------------------------


def factored(gain: float, zeros, poles) -> str:
    """A transfer function ``gain prod(s - z) / prod(s - p)`` in factored text form, real
    roots as ``(s + a)``, complex pairs as ``(s^2 + b s + c)``.

    Parameters
    ----------
    gain : float
        Gain of the transfer function.
    zeros : array_like
        Zeros [rad/s] (complex).
    poles : array_like
        Poles [rad/s] (complex).
    """
    def factors(roots) -> str:
        roots = [complex(*r) if isinstance(r, list | tuple) else complex(r) for r in roots]
        parts = []
        for r in sorted(roots, key=lambda c: (abs(c), c.imag)):
            if r.imag < -1e-9:
                continue
            if abs(r.imag) > 1e-9:
                parts.append(f"(s^2 {-2 * r.real:+.4g} s {abs(r) ** 2:+.5g})")
            elif abs(r.real) < 1e-12:
                parts.append("s")
            else:
                parts.append(f"(s {-r.real:+.4g})")
        return " ".join(parts) or "1"

    return f"{gain:.6g} {factors(zeros)} / [{factors(poles)}]"


def _diff(flexlv: float, ref: float) -> str:
    if ref == 0.0 or not np.isfinite(flexlv):
        return f"{flexlv - ref:+.3g}"
    return f"{100.0 * (flexlv - ref) / abs(ref):+.1f} %"


def _img(path: Path, caption: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


# ------------------------------------------------------------------------------------------
# The comparison with the paper
# ------------------------------------------------------------------------------------------


def _roots(rec: dict, key: str) -> list[complex]:
    return [complex(*r) for r in rec[key]]


def comparison_rows(res: StudyResult) -> list[list]:
    """Rows (quantity, paper, flexlv, difference) of the paper-vs-flexlv table.

    Parameters
    ----------
    res : StudyResult
        Result of the study.
    """
    rows: list[list] = []
    if res.modes is not None:
        hz = [m["frequency_hz"] for m in res.modes.elastic_modes() if m["plane"] == "y"]
        for k, ref in enumerate(paper.BENDING_HZ[:len(hz)]):
            rows.append([f"bending mode {k + 1} frequency [Hz]", ref, hz[k], _diff(hz[k], ref)])
    lin = res.linearization
    dp = lin.design_point()
    rp = _roots(dp["rigid"], "poles")
    unstable = max(p.real for p in rp)
    stable = min(p.real for p in rp)
    form = rigid_pitch_point(lin)
    cal = calibration_factors(res.vehicle_file.aerodynamics) != (1.0, 0.0)
    tag = " (calibrated, decision #85)" if cal else " (tables as written)"
    (zero,) = [z.real for z in _roots(dp["rigid"], "zeros")] or [float("nan")]
    up_ref, down_ref = max(paper.TF_RIGID_POLES), min(paper.TF_RIGID_POLES)
    rows += [
        ["design point: time [s] / Mach", "most unstable point", f"{dp['t_s']:g} / "
         f"{dp['mach']:.2f}", ""],
        [f"TFrigid unstable pole, paper form{tag} [1/s]", up_ref, form.unstable_pole_per_s,
         _diff(form.unstable_pole_per_s, up_ref)],
        [f"TFrigid stable pole, paper form{tag} [1/s]", down_ref, form.stable_pole_per_s,
         _diff(form.stable_pole_per_s, down_ref)],
        [f"TFrigid low zero{tag} [1/s]", paper.TF_RIGID_ZEROS[0], zero,
         _diff(zero, paper.TF_RIGID_ZEROS[0])],
        ["TFrigid unstable pole, full model (gravity kept, #40) [1/s]", up_ref, unstable,
         _diff(unstable, up_ref)],
        ["TFrigid stable pole, full model [1/s]", down_ref, stable, _diff(stable, down_ref)],
        ["TFrigid gain [rad/deg]", paper.TF_RIGID_GAIN, dp["rigid"]["gain"],
         _diff(dp["rigid"]["gain"], paper.TF_RIGID_GAIN)],
        ["TFflex high-frequency gain [rad/deg]", paper.TF_FLEX_GAIN, dp["flexible"]["gain"],
         _diff(dp["flexible"]["gain"], paper.TF_FLEX_GAIN)],
    ]
    zeros = sorted(z.real for z in _roots(dp["flexible"], "zeros") if abs(z.real) > 1.0)
    for ref, z in zip(sorted(v for v in paper.TF_FLEX_ZEROS if abs(v) > 1.0), zeros,
                      strict=False):
        rows.append(["TFflex zero [1/s]", ref, z, _diff(z, ref)])
    fp = [p for p in _roots(dp["flexible"], "poles") if p.imag > 1.0]
    for (b, c), p in zip(paper.TF_FLEX_BENDING_QUADRATICS, sorted(fp, key=abs), strict=False):
        rows.append(["TFflex bending pole: wn [rad/s]", np.sqrt(c), abs(p),
                     _diff(abs(p), np.sqrt(c))])
        rows.append(["TFflex bending pole: zeta", b / (2 * np.sqrt(c)), -p.real / abs(p),
                     _diff(-p.real / abs(p), b / (2 * np.sqrt(c)))])
    _, k_ref = bending_modal_gains(PAPER_TFFLEX_NUM, PAPER_TFFLEX_DEN)
    _, k = bending_modal_gains(dp["flexible"]["num"], dp["flexible"]["den"])
    for j, (a, b) in enumerate(zip(k_ref, k, strict=False)):
        rows.append([f"TFflex modal gain (residue), mode {j + 1} [rad/deg/s^2]", a, b,
                     _diff(b, a)])
    ge = elliptic_lowpass()
    z = np.roots(ge.num)
    p = np.roots(ge.den)
    real_pole = float(-p[np.abs(p.imag) < 1e-9][0].real)
    quad = [q for q in p if q.imag > 1e-9][0]
    rows += [
        ["G_E gain", paper.ELLIPTIC_GAIN, ge.num[0] / ge.den[0],
         _diff(ge.num[0] / ge.den[0], paper.ELLIPTIC_GAIN)],
        ["G_E zero: s^2 + c, c", paper.ELLIPTIC_ZERO_QUADRATIC, abs(z[0]) ** 2,
         _diff(abs(z[0]) ** 2, paper.ELLIPTIC_ZERO_QUADRATIC)],
        ["G_E real pole", paper.ELLIPTIC_REAL_POLE, real_pole,
         _diff(real_pole, paper.ELLIPTIC_REAL_POLE)],
        ["G_E pole pair: s^2 + b s + c, b", paper.ELLIPTIC_POLE_QUADRATIC[0], -2 * quad.real,
         _diff(-2 * quad.real, paper.ELLIPTIC_POLE_QUADRATIC[0])],
        ["G_E pole pair: c", paper.ELLIPTIC_POLE_QUADRATIC[1], abs(quad) ** 2,
         _diff(abs(quad) ** 2, paper.ELLIPTIC_POLE_QUADRATIC[1])],
    ]
    gn = paper_double_notch()
    rows.append(["G_N coefficients", "as published", "the same (exact)",
                 "0" if np.allclose(np.polymul([1, *paper.NOTCH_NUM_QUADRATICS[0]],
                                               [1, *paper.NOTCH_NUM_QUADRATICS[1]]), gn.num)
                 else "differs"])
    for name in ("notch", "elliptic"):
        # the paper's convention (gimbal following the command, continuous loop); the loop
        # as it flies (servo and hold) is in the control-design table
        fl = _paper_loop(res.loops[name]).flexible
        up = [g for g in fl.gain_margins if g.db > 0]
        gm = min(up, key=lambda g: g.db) if up else None
        rows.append([f"{name}: flexible loop at the design point (paper's convention)",
                     "stable", "stable" if fl.closed_loop_stable else "UNSTABLE", ""])
        rows.append([f"{name}: high-frequency gain margin [dB] / phase margin [deg] (paper's "
                     "convention)", "notch better than elliptic",
                     f"{gm.db:.2f} at {gm.rad_s:.3g} rad/s / {fl.phase_margin_deg:.1f}"
                     if gm else f"none / {fl.phase_margin_deg:.1f}", ""])
    better = _notch_better(res)
    rows.append(["notch has the larger gain and phase margins", "yes", "yes" if better else "no",
                 "" if better else "differs"])
    rows.append(["unfiltered flexible loop", "unstable",
                 "stable" if _paper_loop(res.loops["none"]).flexible.closed_loop_stable
                 else "unstable", ""])
    for name in ("notch", "elliptic"):
        f = res.flights[name]
        err = f.summary()["max_abs_attitude_error_deg"]
        rows.append([f"{name}: nominal flight with 10-kt wind", paper.NOMINAL_ERROR_STATEMENT,
                     f"{f.status}, max error roll/pitch/yaw {err['roll']:.3f}/"
                     f"{err['pitch']:.3f}/{err['yaw']:.3f} deg", ""])
    f = res.flights["none"]
    onset = f.outcome.onset_s if f.outcome is not None else f.t_end
    rows.append(["unfiltered nonlinear flight", "unstable",
                 f"{f.status}" + (f", onset {onset:.2f} s ({f.cause})" if f.cause else ""),
                 ""])
    for name, ref in (("elliptic", paper.THRESHOLD_ELLIPTIC), ("notch", paper.THRESHOLD_NOTCH)):
        r = res.robustness[name]
        rows.append([f"{name}: stable up to +- modal variation (nonlinear flights)",
                     f"{100 * ref:.0f} %", f"{100 * r.threshold_fraction:.1f} %",
                     f"{100 * (r.threshold_fraction - ref):+.1f} points"])
        if r.linear is not None:
            lt = r.linear.threshold_fraction
            rows.append([f"{name}: stable up to +- modal variation (linear flight loop along "
                         "the trajectory)", f"{100 * ref:.0f} %", f"{100 * lt:.1f} % (set at "
                         f"t = {r.linear.critical_time_s:g} s)",
                         f"{100 * (lt - ref):+.1f} points"])
    return rows


def _driver_text(sensitivity: dict | None) -> str:
    """The factor that drives a robustness search's failures, with its KS distance."""
    if not sensitivity or not sensitivity.get("driving_factor"):
        return "no failure"
    top = sensitivity["failure"][0]
    return f"{top['factor']} ({top['ks_distance']:.2f})"


def _step_check_html(checks: dict) -> str:
    """One line per step check; a verdict that flips at half the step in red."""
    lines = []
    for where, c in checks.items():
        if not c:
            continue
        text = (f"{html.escape(where)}: {c['runs']} runs re-flown at half the step, "
                f"{len(c['verdict_flips'])} verdict flips, largest metric change "
                f"{c['max_metric_change']:.2g}")
        lines.append(RED.format(text) if c["verdict_flips"] else text)
    return "<p>Step check: " + "; ".join(lines) + ".</p>" if lines else ""


def _paper_loop(la):
    """The paper's convention of a loop analysis (the analysis itself if it is one)."""
    return la.paper if getattr(la, "paper", None) is not None else la


def _notch_better(res: StudyResult) -> bool:
    def upper(m) -> float:
        up = [g.db for g in m.gain_margins if g.db > 0]
        return min(up) if up else float("inf")

    n = _paper_loop(res.loops["notch"]).flexible
    e = _paper_loop(res.loops["elliptic"]).flexible
    return upper(n) > upper(e) and n.phase_margin_deg > e.phase_margin_deg


# ------------------------------------------------------------------------------------------
# Files
# ------------------------------------------------------------------------------------------


@checked_arguments
def write_study(res: StudyResult, out: Path) -> Path:
    """Write every table, figure and ``report.html`` of a study into ``out``; returns the
    report's path.

    Parameters
    ----------
    res : StudyResult
        Result of the study.
    out : pathlib.Path
        Output folder.
    """
    out.mkdir(parents=True, exist_ok=True)
    figs: list[tuple[str, str, str]] = []  # (section, file, caption)

    def fig(section: str, name: str, figure, caption: str) -> None:
        save_figure(figure, str(out / name))
        figs.append((section, name, caption))

    vf = res.vehicle_file
    mp = vf.mass_properties
    inertial = pd.DataFrame({"fuel_fraction": mp.fuel_fraction, "mass_kg": mp.mass_kg,
                             "cg_from_nose_mm": mp.cg_from_nose_mm, "jxx_kgm2": mp.jxx_kgm2,
                             "jyy_kgm2": mp.jyy_kgm2, "jzz_kgm2": mp.jzz_kgm2})
    inertial.to_csv(out / "inertial_data.csv", index=False)
    if res.modes is not None:
        (out / "modes.json").write_text(json_text(res.modes.to_dict()))
        pd.DataFrame(res.modes.elastic_modes()).to_csv(out / "mode_frequencies.csv",
                                                      index=False, float_format="%.9g")
        res.modes.to_pandas().to_csv(out / "mode_shapes.csv", index=False, float_format="%.9g")
        fig("modes", "bending_shapes.png", plot_bending_shapes(res.modes),
            "Bending mode shapes (as flown: beam shapes x shape_scale)")
        fig("modes", "displacement_slope.png", plot_displacement_and_slope(res.modes),
            "Mode displacement and slope along the body, sensor and nozzle stations")
    lin = res.linearization
    (out / "design_point.json").write_text(json_text(lin.design_point()))
    (out / "linear_models.json").write_text(json_text(
        {"channels": channel_signals(lin), "models": lin.models()}, indent=None))
    lin.to_pandas().to_csv(out / "linear_coefficients.csv", index=False, float_format="%.9g")
    fig("linear", "bode_rigid_vs_flexible.png", plot_rigid_vs_flexible_bode(lin),
        "Comparison of rigid and flexible dynamics (theta/delta_E at the design point)")
    fig("linear", "poles_along_trajectory.png", plot_poles_along_trajectory(lin),
        "Unstable rigid pole, Mach and dynamic pressure along the trajectory")
    fig("linear", "coefficients_along_trajectory.png", plot_coefficients_along_trajectory(lin),
        "Coefficients of Eqs. PitchLinearModel / RollLinearModel along the trajectory")
    for name, la in res.loops.items():
        (out / f"margins_{name}.json").write_text(json_text(la.margins_record()))
    shown = [res.loops[n] for n in res.filters]
    compared = " and ".join(res.filters)
    fig("control", "step_comparison.png", plot_step_comparison(shown),
        f"Step response comparison: {compared} filters")
    fig("control", "loop_bode_comparison.png", plot_loop_bode_comparison(shown),
        f"Frequency response comparison: {compared} filters (loop broken at the actuator)")
    fig("control", "nichols.png", plot_nichols(shown), "Nichols chart of the flexible loop")
    fig("control", "margins_along_trajectory.png", plot_margins_along_trajectory(shown),
        "Margins of the flexible loop along the trajectory")
    summaries = {}
    for name, f in res.flights.items():
        summaries[name] = f.summary()
        df = f.to_pandas()
        # the table at 10 Hz (the plots use every 100-Hz sample); full rate in parquet
        df.iloc[::10].to_csv(out / f"flight_{name}.csv", index=False, float_format="%.9g")
        df.to_parquet(out / f"flight_{name}.parquet", index=False)
        if name in (*res.filters, "none"):
            label = "unfiltered" if name == "none" else f"{name} filter"
            fig("flights", f"euler_angles_{name}.png", plot_euler_angles(
                df, f"Nominal performance ({label}): attitude and attitude errors"),
                f"Attitude and attitude errors (from the error quaternion), {label}")
            fig("flights", f"controller_commands_{name}.png", plot_controller_commands(
                df, f"Nominal performance ({label}): controller commands"),
                f"Controller commands, {label}")
    (out / "flights.json").write_text(json_text(summaries))
    fig("flights", "nominal_flights.png", plot_nominal_flights(
        {n: res.flights[n].to_pandas() for n in res.filters}),
        "Nominal flights of the filters: attitude errors and commands")
    camp = res.campaign
    cdf = camp.to_pandas()
    write_runs_csv(camp.records, out / "runs.csv")
    (out / "montecarlo_summary.json").write_text(json_text(camp.summary()))
    fig("mc", "outcome_scatter.png", plot_outcome_scatter(cdf),
        f"Monte Carlo at +-{100 * res.settings.campaign_spread:.0f} % "
        f"({res.campaign.spec.filter_name}): outcome")
    fig("mc", "metric_histograms.png", plot_metric_histograms(cdf), "Metrics of the stable runs")

    envelope = stable_error_histories(camp, res.settings.envelope_runs)
    if envelope is not None:
        fig("mc", "error_envelope.png", plot_error_envelope(*envelope),
            "Attitude-error envelope of the stable runs")
    for name, r in res.robustness.items():
        cert = res.certificates.get(name)
        (out / f"robustness_{name}.json").write_text(json_text(
            r.to_dict() | ({} if cert is None else {"certificate": cert.summary()})))
    if res.certificates:
        (out / "certificate.json").write_text(json_text(
            {"vehicle": res.prepared.name,
             "loops": [c.to_dict() for c in res.certificates.values()]}))
        fig("certificate", "certificate.png", plot_certificates(
            list(res.certificates.values()),
            {c.label: (c.times_s, c.frozen_increase_db, c.frozen_reduction_db)
             for c in res.certificates.values()}),
            "Time-varying certificate per window and the certified gain bounds")
    fig("mc", "robustness_levels.png", plot_robustness_levels(
        {n: list(r.levels) for n, r in res.robustness.items()}),
        "Robustness to modal uncertainty: stable fraction of each level")
    if res.time_margins:
        (out / "time_domain_margins.json").write_text(json_text(
            {name: m.to_dict() for name, m in res.time_margins.items()}))
    if res.telemetry is not None:
        (out / "telemetry.json").write_text(json_text(res.telemetry.to_dict()))
        fig("telemetry", "telemetry.png", plot_telemetry_comparison(res.telemetry),
            "Rigid nominal flight against the flights' webcast telemetry")
    if res.couplings is not None:
        (out / "couplings.json").write_text(json_text(res.couplings.to_dict()))
        for name, figure, caption in write_coupling_figures(res.couplings):
            fig("couplings", name, figure, caption)
    report = out / "report.html"
    report.write_text(_html(res, out, inertial, summaries, figs))
    return report


def _margin_cell(value, rad_s, fmt: str = "{:.2f}") -> str:
    return "none" if value is None else f"{fmt.format(value)} at {rad_s:.3g} rad/s"


def _phase_cell(r: dict) -> str:
    if r.get("phase_margin_abs_deg") is None:
        return "none (|L| < 1)"
    return (f"{r['phase_margin_abs_deg']:.1f} ({r['phase_margin_direction']}) at "
            f"{r['phase_margin_crossover_rad_s']:.3g} rad/s")


def _disk_cell(d: dict | None) -> str:
    if not d or not d["closed_loop_stable"] or d["alpha"] is None:
        return "none (closed loop unstable)" if d else ""
    return (f"{d['alpha']:.3f} (+-{d['gain_increase_db']:.2f} dB, "
            f"+-{d['phase_deg']:.1f} deg)")


def _along_cell(r: dict, key: str) -> str:
    if not r["along_trajectory"]:
        return "(design point only)"
    vals = [p[key] for p in r["along_trajectory"] if p.get(key) is not None]
    return f"{min(vals):.2f}" if vals else "none"


def _gain_rows(vf, design_t_s: float) -> tuple[list[str], list[list], str]:
    """The file's gains: one row per schedule time per channel (or one for fixed gains),
    and the values at the design point."""
    rows = []
    scheduled = []
    for label, ch in (("pitch and yaw", vf.control.pitch_yaw), ("roll", vf.control.roll)):
        ts = ch.times()
        names = ("attitude_gain_deg_per_rad", "integral_ratio_per_s", "rate_gain_deg_per_rad_s")
        tables = [ch.table(n) for n in names]
        if ch.schedule_time_s is not None:
            scheduled.append(label)
            for k, t in enumerate(ts):
                rows.append([label, f"{t:g} s", *(float(tb[k]) for tb in tables)])
        at = [float(np.interp(design_t_s, ts, tb)) for tb in tables]
        rows.append([label, f"design point ({design_t_s:g} s)", *at])
    note = (f"scheduled in time for {' and '.join(scheduled)}, interpolated linearly as the "
            "flight computer does" if scheduled else "fixed gains")
    return (["channel", "time", "K_att [deg/rad]", "k_int [1/s]", "K_rate [deg/(rad/s)]"],
            rows, note)


def _loop_rows(res: StudyResult, summaries: dict) -> tuple[list[list], list[str]]:
    rows, flags = [], []
    for name, la in res.loops.items():
        rec = la.margins_record()
        flight = res.flights.get(name)
        verdict = flight.status if flight is not None else ""
        linear_ok = all(rec[a]["flexible_closed_loop_stable"] and all(
            p["closed_loop_stable"] for p in rec[a]["along_trajectory"])
            for a in ("pitch", "yaw", "roll") if a in rec)
        disagree = flight is not None and linear_ok != (flight.status == "ok")
        if disagree:
            flags.append(name)
        for axis in ("pitch", "yaw", "roll"):
            block = rec.get(axis) or (rec if axis == "pitch" else None)
            if block is None:
                continue
            for label, r in (("flight loop", block), ("paper's convention",
                                                      block.get("paper_convention"))):
                if r is None:
                    continue
                rows.append([
                    name, axis, label,
                    "stable" if r["flexible_closed_loop_stable"] else "UNSTABLE",
                    _margin_cell(r["gain_increase_margin_db"], r["gain_increase_rad_s"]),
                    _margin_cell(r["gain_reduction_margin_db"], r["gain_reduction_rad_s"]),
                    _phase_cell(r), _disk_cell(r.get("disk_margin")),
                    ", ".join(f"{p:.1f}" for p in r["bending_peaks_db"]) or "-",
                    _along_cell(r, "gain_increase_margin_db") if not r["along_trajectory"]
                    else _along_cell(r, "gain_increase_margin_db") + " / "
                    + _along_cell(r, "gain_reduction_margin_db"),
                    (Html(RED.format(html.escape(verdict))) if disagree else verdict)
                    if label == "flight loop" and axis == "pitch" else ""])
    return rows, flags


def _actuator_rows(res: StudyResult) -> dict | None:
    rows = []
    n = 0
    for name in res.filters:
        la = res.loops.get(name)
        if la is None or not la.actuator_loops:
            continue
        for a in la.actuator_loops:
            r = a.to_dict()
            n = max(n, a.engine)
            rows.append([name, a.engine, a.input, "stable" if r["closed_loop_stable"]
                         else "UNSTABLE",
                         _margin_cell(r["gain_increase_margin_db"], r["gain_increase_rad_s"]),
                         _margin_cell(r["gain_reduction_margin_db"], r["gain_reduction_rad_s"]),
                         _phase_cell(r), _disk_cell(r["disk_margin"])])
    if not rows:
        return None
    return {"engines": n, "count": len(rows) // max(1, len(res.filters)), "rows": rows,
            "header": ["filter", "engine", "gimbal command", "closed loop",
                       "gain increase margin [dB]", "gain reduction margin [dB]",
                       "phase margin [deg]", "disk margin alpha (gain, phase)"]}


def _environment():
    import jinja2
    from markupsafe import Markup

    env = jinja2.Environment(loader=jinja2.PackageLoader("flexlv.report", "templates"),
                             autoescape=jinja2.select_autoescape(["html", "j2"]),
                             trim_blocks=True, lstrip_blocks=True,
                             undefined=jinja2.StrictUndefined)

    def cell_markup(x) -> Markup:
        return Markup(cell(x))

    env.filters["cell"] = cell_markup
    return env


_STYLE = ("body{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em}"
          "table{border-collapse:collapse;margin:0.5em 0}td,th{border:1px solid #bbb;"
          "padding:3px 8px;font-size:90%}th{background:#eee}img{max-width:100%}"
          "figure{margin:1em 0}figcaption{font-size:90%;color:#444}pre{background:#f6f6f6;"
          "padding:0.5em;overflow-x:auto}dd{margin-bottom:0.4em}")


def report_context(res: StudyResult, out: Path, inertial: pd.DataFrame, summaries: dict,
                   figs: list[tuple[str, str, str]]) -> dict:
    """The values the report template (``report/templates/study.html.j2``) shows: every
    number from the vehicle file and the run (the paper's only in ``paper``).

    Parameters
    ----------
    res : StudyResult
        Result of the study.
    out : pathlib.Path
        Folder holding the figures.
    inertial : pandas.DataFrame
        The inertial-data table.
    summaries : dict
        Flight summaries by name.
    figs : list of tuple
        ``(section, file, caption)`` of every figure written.
    """
    vf = res.vehicle_file
    lin = res.linearization
    dp = lin.design_point()
    fig: dict[str, list] = {k: [] for k in ("modes", "linear", "control", "flights", "mc",
                                            "telemetry", "couplings", "certificate")}
    for section, name, caption in figs:
        fig.setdefault(section, []).append(
            {"caption": caption,
             "data": base64.b64encode((out / name).read_bytes()).decode("ascii")})
    modes = None
    if res.modes is not None:
        em = [m for m in res.modes.elastic_modes() if m["plane"] == "y"]
        modes = {"header": ["mode", "frequency [Hz]", "damping", "phi nozzle [1/kg^0.5]",
                            "sigma nozzle [1/(m kg^0.5)]", "phi sensor", "sigma sensor"],
                 "rows": [[m["bending_order"], m["frequency_hz"], m["damping"],
                           m["phi_nozzle"], m["sigma_nozzle"], m["phi_sensor"],
                           m["sigma_sensor"]] for m in em]}
    loop_rows, flags = _loop_rows(res, summaries)
    gh, gr, gnote = _gain_rows(vf, lin.design_time)
    a = vf.actuator
    cs = res.campaign.summary()
    couplings = ""
    if res.couplings is not None:
        couplings = "\n".join(couplings_html(res.couplings, "".join(
            _img(out / f, c) for s, f, c in figs if s == "couplings")))
    return {
        "style": _STYLE, "vehicle_name": vf.vehicle.name,
        "version": getattr(flexlv, "__version__", ""), "machine": platform.machine(),
        "python": platform.python_version(), "settings": str(res.settings),
        "step_times": ", ".join(f"{k} {v:.1f} s" for k, v in res.step_times_s.items()),
        "paper": {"rows": comparison_rows(res)} if res.is_paper_vehicle else None,
        "inertial": {"header": list(inertial.columns), "rows": inertial.values.tolist()},
        "modes": modes, "fig": fig,
        "linear": {"count": len(lin.times), "wall_s": lin.wall_time_s, "t_s": dp["t_s"],
                   "mach": dp["mach"], "qbar_kpa": dp["qbar_pa"] / 1000.0,
                   "aero": ("resampled from their monotone cubic interpolant "
                            "(continuous slopes)" if vf.aerodynamics.interpolation
                            == "monotone_cubic" else "bilinear on the file's nodes"),
                   "rigid": factored(dp["rigid"]["gain"], _roots(dp["rigid"], "zeros"),
                                     _roots(dp["rigid"], "poles")),
                   "flexible": factored(dp["flexible"]["gain"], _roots(dp["flexible"], "zeros"),
                                        _roots(dp["flexible"], "poles"))},
        "fc": {"rate_hz": vf.control.flight_computer_rate_hz,
               "engines": len(vf.propulsion.engines),
               "gimbal_limit_deg": vf.control.gimbal_command_limit_deg,
               "act_wn": a.natural_frequency_rad_s, "act_zeta": a.damping_ratio,
               "act_rate": a.rate_limit_deg_s, "act_pos": a.position_limit_deg},
        "gains": {"header": gh, "rows": gr, "note": gnote},
        "filters": [[name, "declared in the vehicle file" if name in
                     res.prepared.declared_filters else "built-in, designed on this "
                     "vehicle's modes", " ".join(f"{c:.6g}" for c in
                                                 la.controller.bending_filter.num),
                     " ".join(f"{c:.6g}" for c in la.controller.bending_filter.den)]
                    for name, la in res.loops.items()],
        "loops": {"rows": loop_rows, "flags": flags,
                  "header": ["filter", "channel", "loop", "at the design point",
                             "gain increase margin [dB]", "gain reduction margin [dB]",
                             "phase margin [deg]", "disk margin alpha (gain, phase)",
                             "bending peaks [dB]",
                             "smallest increase / reduction margin along the flight [dB]",
                             "nonlinear flight"]},
        "actuators": _actuator_rows(res),
        "flights": {"header": ["flight", "status", "cause", "end [s]", "max roll error [deg]",
                               "max pitch error [deg]", "max yaw error [deg]",
                               "max gimbal [deg]", "altitude [km]", "speed [m/s]"],
                    "rows": [[n, s["status"], s["cause"], s["t_final_s"],
                              s["max_abs_attitude_error_deg"]["roll"],
                              s["max_abs_attitude_error_deg"]["pitch"],
                              s["max_abs_attitude_error_deg"]["yaw"], s["max_gimbal_deg"],
                              s["final_altitude_m"] / 1000.0, s["final_speed_mps"]]
                             for n, s in summaries.items()]},
        "mc": {"runs": cs["runs"], "spread_pct": 100 * res.settings.campaign_spread,
               "filter": cs["bending_filter"], "stable": cs["stable"],
               "limit_cycle": cs["limit_cycle"], "diverged": cs["diverged"],
               "wall_s": cs["wall_time_s"],
               "step_check": _step_check_html(
                   {"campaign": cs["step_check"]}
                   | {f"robustness {n} at +-{k}": c for n, r in res.robustness.items()
                      for k, c in (r.step_check or {}).items()}),
               "header": ["filter", "nonlinear: stable up to [+- %]",
                          "nonlinear: first unstable level [+- %]",
                          "linear: stable up to [+- %]", "linear: critical time [s]",
                          "failures driven by (KS distance)", "levels", "wall time [s]"],
               "rows": [[n, 100 * r.threshold_fraction,
                         None if np.isnan(r.first_unstable_fraction)
                         else 100 * r.first_unstable_fraction,
                         None if r.linear is None else 100 * r.linear.threshold_fraction,
                         None if r.linear is None else r.linear.critical_time_s,
                         _driver_text(r.sensitivity), len(r.levels), r.wall_time_s]
                        for n, r in res.robustness.items()]},
        "couplings": couplings,
        "time_margins": _time_margin_rows(res),
        "certificate": _certificate_rows(res),
        "telemetry": _telemetry_rows(res),
        "glossary": [(k.replace("_", " "), v) for k, v in MARGIN_CONVENTIONS.items()],
    }


def _telemetry_rows(res: StudyResult) -> dict | None:
    """The nominal flight beside the flown telemetry: one row per comparison time and one
    at MECO (None without a telemetry data set)."""
    c = res.telemetry
    if c is None:
        return None
    rows = [["MECO" if r.at == "MECO" else f"{r.time_s:g}", r.flexlv_altitude_m / 1000.0,
             r.telemetry_altitude_m / 1000.0,
             f"{r.telemetry_altitude_min_m / 1000:.2f}-{r.telemetry_altitude_max_m / 1000:.2f}",
             100.0 * r.altitude_error, r.flexlv_speed_mps, r.telemetry_speed_mps,
             f"{r.telemetry_speed_min_mps:.0f}-{r.telemetry_speed_max_mps:.0f}",
             100.0 * r.speed_error] for r in c.to_pandas().itertuples()]
    return {"header": ["t [s]", "altitude [km]", "telemetry mean [km]", "range [km]",
                       "error [%]", "speed [m/s]", "telemetry mean [m/s]", "range [m/s]",
                       "error [%]"], "rows": rows,
            "missions": ", ".join(f"{m.name} ({m.date})" for m in c.missions),
            "within": c.within(), "meco_s": c.meco_s}


def _certificate_rows(res: StudyResult) -> dict | None:
    """The time-varying certificate of each filter: windows by verdict, the certified
    decay rates, and the certified gain bounds beside the frozen-time gain margins of the
    same loop, with the solver and wall times (None when the study made none)."""
    if not res.certificates:
        return None
    rows = []
    for name, c in res.certificates.items():
        s = c.summary()
        n = s["counts"]
        rate = s["decay_rate_per_s"]
        g = s["gain"]

        def bound(direction: str, key: str, g=g):  # noqa: ANN202
            return None if direction not in g else g[direction][key]

        rows.append([name, c.axis, s["windows"], n["certified"], n["neutral"],
                     n["not certified"], None if rate is None else rate[0],
                     bound("increase", "certified_db"), bound("increase", "frozen_db"),
                     bound("reduction", "certified_db"), bound("reduction", "frozen_db"),
                     s["solve_time_s"], s["wall_time_s"]])
    first = next(iter(res.certificates.values()))
    # per window, grouped by 10 s of flight: each filter's verdicts and its smallest
    # verified decay rate there beside the frozen-time rate (certificate.json has them all)
    edges = np.arange(np.floor(first.certificate.windows[0].t0_s / 10.0) * 10.0,
                      first.certificate.windows[-1].t1_s + 10.0, 10.0)
    per_window = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        row: list = [f"{a:g}-{b:g}"]
        for c in res.certificates.values():
            ws = [w for w in c.certificate.windows if a <= w.t0_s < b]
            if not ws:
                row += [None, None, None]
                continue
            verdicts = {v: sum(w.verdict == v for w in ws) for v in
                        ("certified", "neutral", "not certified")}
            row += [", ".join(f"{n} {v}" for v, n in verdicts.items() if n),
                    min(w.decay_rate_per_s for w in ws),
                    min(-w.frozen_max_real_per_s for w in ws)]
        if len(row) > 1 and any(x is not None for x in row[1:]):
            per_window.append(row)
    window_header = ["time [s]"] + [
        h for name in res.certificates
        for h in (f"{name}: windows", f"{name}: smallest certified rate [1/s]",
                  f"{name}: smallest frozen-time rate [1/s]")]
    return {"window_header": window_header, "window_rows": per_window,
            "header": ["filter", "axis", "windows", "certified", "neutral", "not certified",
                       "smallest certified decay rate [1/s]",
                       "gain increase: certified [dB]", "frozen-time [dB]",
                       "gain reduction: certified [dB]", "frozen-time [dB]",
                       "solver time [s]", "wall time [s]"], "rows": rows,
            "loop": first.loop, "span": f"{first.certificate.windows[0].t0_s:g}-"
            f"{first.certificate.windows[-1].t1_s:g} s"}


def _time_margin_rows(res: StudyResult) -> dict | None:
    """The time-domain margins beside the frequency-domain ones of the same flight loop:
    one row per filter, axis and margin (None when the study measured none)."""
    if not res.time_margins:
        return None
    rows = []
    for name, m in res.time_margins.items():
        df = m.to_pandas()
        for r in df.itertuples():
            scale, unit = (1000.0, "ms") if r.unit == "s" else (1.0, "dB")
            fd = None if r.frequency_domain is None else scale * r.frequency_domain
            rows.append([name, r.axis, f"{r.margin.replace('_', ' ')} [{unit}]",
                         scale * r.time_domain_ok, scale * r.time_domain_not_ok, fd,
                         r.frequency_domain_t_s])
    first = next(iter(res.time_margins.values()))
    return {"header": ["filter", "axis", "margin", "nonlinear flight: ok up to",
                       "nonlinear flight: not ok at", "flight loop, frequency domain",
                       "set at [s]"], "rows": rows,
            "flights": sum(m.flights for m in res.time_margins.values()),
            "wall_s": sum(m.wall_time_s for m in res.time_margins.values()),
            "window": "the whole flight" if first.window_s is None else
            f"{first.window_s[0]:g}-{first.window_s[1]:g} s"}


def _html(res: StudyResult, out: Path, inertial: pd.DataFrame, summaries: dict,
          figs: list[tuple[str, str, str]]) -> str:
    """``report.html``: :func:`report_context` through the jinja2 template."""
    ctx = report_context(res, out, inertial, summaries, figs)
    return _environment().get_template("study.html.j2").render(**ctx) + "\n"
