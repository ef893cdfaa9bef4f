"""Figures of the time-varying certificate: per window, the certified decay rate beside the
frozen-time rate, and the frozen-time gain margins along the flight beside the certified
gain bounds (``flexlv certify``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure, SubFigure

from flexlv.control.stability import NEUTRAL_GROWTH_RATE_PER_S
from flexlv.plots import subplots_for, tight_layout

if TYPE_CHECKING:
    from flexlv.control.loop_certificate import LoopCertificate

#: Marker colours of the verdicts.
VERDICT_COLOURS = {"certified": "tab:green", "neutral": "tab:orange",
                   "not certified": "tab:red"}


def plot_certificates(results: Sequence[LoopCertificate], frozen_margins: dict | None = None,
                      *, fig: Figure | SubFigure | None = None) -> Figure | SubFigure:
    """Top: each loop's certified decay rate per window [1/s] (markers coloured by verdict)
    and the frozen-time rate (minus the largest real part of the models' eigenvalues,
    dashed), with the neutral band. Bottom: the frozen-time gain margins along the flight
    [dB] (``frozen_margins``: label -> (times [s], increase [dB], reduction [dB])) and the
    certified bounds (horizontal lines).

    Parameters
    ----------
    results : sequence of LoopCertificate
        The loops.
    frozen_margins : dict, optional
        Per loop label, the frozen-time margins along the flight.
    fig : Figure or SubFigure, optional
        Draw into this (empty) figure.
    """
    fig, (top, bottom) = subplots_for(fig, 2, 1, figsize=(9.0, 7.0), sharex=True)
    for i, r in enumerate(results):
        colour = f"C{i}"
        label = f"{r.bending_filter} {r.axis}"
        ws = r.certificate.windows
        mid = np.array([0.5 * (w.t0_s + w.t1_s) for w in ws])
        rate = np.array([w.decay_rate_per_s for w in ws])
        frozen = -np.array([w.frozen_max_real_per_s for w in ws])
        top.plot(mid, frozen, "--", color=colour, lw=1.0, label=f"{label}: frozen-time")
        top.plot(mid, rate, "-", color=colour, lw=1.2, label=f"{label}: certified")
        for verdict, c in VERDICT_COLOURS.items():
            sel = np.array([w.verdict == verdict for w in ws])
            if sel.any():
                top.scatter(mid[sel], rate[sel], s=8, color=c, zorder=3,
                            label=verdict if i == 0 else None)
        margins = (frozen_margins or {}).get(label)
        if margins is not None:
            t, up, down = (np.asarray(x, float) for x in margins)
            span = (t >= ws[0].t0_s - 1e-9) & (t <= ws[-1].t1_s + 1e-9)
            t, up, down = t[span], up[span], down[span]
            bottom.plot(t, up, "-", color=colour, lw=1.0, label=f"{label}: frozen increase")
            bottom.plot(t, down, ":", color=colour, lw=1.0, label=f"{label}: frozen reduction")
        for g in r.gain:
            if g.certified_db is not None:
                bottom.axhline(g.certified_db, color=colour, lw=1.6,
                               ls="-" if g.direction == "increase" else ":", alpha=0.6)
    nu = NEUTRAL_GROWTH_RATE_PER_S
    top.axhspan(-nu, nu, color="0.85", zorder=0, label="neutral band")
    top.set_ylabel("decay rate [1/s]")
    top.set_title("Lyapunov certificate per window (solid) and frozen-time rate (dashed)")
    top.legend(fontsize=7, ncol=2)
    top.grid(True, alpha=0.3)
    bottom.set_ylabel("gain margin [dB]")
    bottom.set_xlabel("time [s]")
    bottom.set_title("frozen-time gain margins along the flight; certified bounds (thick)")
    bottom.legend(fontsize=7, ncol=2)
    bottom.grid(True, alpha=0.3)
    tight_layout(fig)
    return fig
