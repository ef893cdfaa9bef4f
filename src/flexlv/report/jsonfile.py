"""The one JSON writer of flexlv's output files: strict JSON (RFC 8259) everywhere.

Python's ``json.dumps`` writes a non-finite float as the bare token ``NaN`` or
``Infinity``, which is not JSON (a campaign summary with no runs, an outcome without an
onset). Every file flexlv writes goes through :func:`json_text`: non-finite floats become
``null``, numpy scalars and arrays plain numbers and lists.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def _plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_plain(v) for v in obj.tolist()]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def json_text(obj: Any, indent: int | None = 2) -> str:
    """``obj`` as strict JSON text with a final newline (non-finite floats -> null).

    Parameters
    ----------
    obj : object
        JSON-ready value (dicts, lists, numbers, strings, None).
    indent : int or None, optional
        Indentation (default 2; None: one line).
    """
    return json.dumps(_plain(obj), indent=indent, allow_nan=False) + "\n"
