"""Checks shared by the option objects (:class:`~flexlv.flight.simulate.SimulationOptions`,
:class:`~flexlv.campaigns.spec.CampaignSpec`): plain Python, no numerics."""

from __future__ import annotations

import math
import numbers

from flexlv.errors import FlexlvInputError

__all__ = ["count_argument", "is_finite_number", "is_integer"]


def is_finite_number(value: object) -> bool:
    """True for a real, finite number that is not a bool (an int too large for a float,
    a string, None, nan and inf are not).

    Parameters
    ----------
    value : object
        The value to check.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return False
    try:
        return math.isfinite(float(value))
    except (OverflowError, ValueError, TypeError):
        return False


def is_integer(value: object) -> bool:
    """True for an integer that is not a bool (Python or numpy).

    Parameters
    ----------
    value : object
        The value to check.
    """
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def count_argument(value: object, name: str, minimum: int = 1) -> int:
    """``value`` as an ``int`` when it is an integer ``>= minimum``; otherwise the public
    function's argument is refused with its name (``workers="2"`` -> "workers: expected an
    integer >= 1, got '2'"), not with a ``TypeError`` from deep inside.

    Parameters
    ----------
    value : object
        The argument.
    name : str
        Its name, as the caller wrote it.
    minimum : int, optional
        The smallest value allowed (default 1).

    Raises
    ------
    FlexlvInputError
        Naming the argument and what it got.
    """
    if not is_integer(value) or value < minimum:
        raise FlexlvInputError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return int(value)
