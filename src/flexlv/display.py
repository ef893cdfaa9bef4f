"""Notebook display of result objects: a small HTML table of a summary (``_repr_html_``).
Plain Python and the standard library only, so every layer may use it."""

from __future__ import annotations

import html
import math
from collections.abc import Mapping

__all__ = ["summary_html"]


def _cell(value: object) -> str:
    """One value as table text: floats to 6 significant figures, nested values in brief."""
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.6g}"
    if isinstance(value, Mapping):
        return ", ".join(f"{k}: {_cell(v)}" for k, v in value.items())
    if isinstance(value, list | tuple):
        text = ", ".join(_cell(v) for v in value[:6])
        return text + (", ..." if len(value) > 6 else "")
    return str(value)


def summary_html(title: str, summary: Mapping[str, object]) -> str:
    """An HTML table of ``summary`` (one row per key) under ``title``, every text escaped.

    Parameters
    ----------
    title : str
        Caption of the table.
    summary : Mapping
        Key -> value (numbers, text, short lists or nested mappings).

    Returns
    -------
    str
        ``<table>`` markup for Jupyter's rich display.
    """
    rows = "".join(f"<tr><th style='text-align:left'>{html.escape(str(k))}</th>"
                   f"<td style='text-align:left'>{html.escape(_cell(v))}</td></tr>"
                   for k, v in summary.items())
    return f"<table><caption>{html.escape(title)}</caption>{rows}</table>"
