"""A float table's CSV file as pandas writes it, without pandas' per-value formatting.

``DataFrame.to_csv(float_format="%.9g")`` formats each value through a Python call: 2.2 s
for a 165-s flight's 16,501 x 94 table on the 2-core machine, a third of the warm
``flexlv simulate`` (docs/decisions.md #89). :func:`write_float_csv` formats a whole row
with one ``%`` and writes the same bytes (NaN as an empty field, pandas' default
``na_rep``); a table with a column that is not float64 goes to pandas.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["write_float_csv"]

_NAN_FIELD = re.compile(r"(?<![^,\n])nan(?![^,\n])")


def write_float_csv(df: pd.DataFrame, path: str | Path, float_format: str = "%.9g") -> None:
    """Write ``df`` without its index, as ``df.to_csv(path, index=False,
    float_format=float_format)`` does, byte for byte.

    Parameters
    ----------
    df : pandas.DataFrame
        The table; every column float64 for the fast path (otherwise pandas writes it).
    path : str or Path
        The CSV file.
    float_format : str, optional
        ``%`` format of one value (default ``"%.9g"``).
    """
    names = [str(c) for c in df.columns]
    plain = all(re.fullmatch(r"[A-Za-z0-9_.()\[\] /+-]*", n) for n in names)
    if (not plain or df.shape[1] == 0 or df.columns.nlevels != 1
            or any(dt != np.float64 for dt in df.dtypes)):
        df.to_csv(path, index=False, float_format=float_format)
        return
    values = df.to_numpy(dtype=np.float64)
    row = ",".join([float_format] * values.shape[1])
    body = "\n".join([row % tuple(r) for r in values.tolist()])
    if values.size and np.isnan(values).any():
        body = _NAN_FIELD.sub("", body)
    text = ",".join(names) + "\n" + (body + "\n" if values.shape[0] else "")
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(text)
