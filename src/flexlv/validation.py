"""Checks shared by the option objects (:class:`~flexlv.flight.simulate.SimulationOptions`,
:class:`~flexlv.campaigns.spec.CampaignSpec`) and the public functions' arguments
(:func:`checked_arguments`): plain Python, no numerics."""

from __future__ import annotations

import functools
import inspect
import math
import numbers
import os
import re
import sys
from collections.abc import Callable

from flexlv.errors import ArgumentError, FlexlvInputError

__all__ = ["checked_arguments", "count_argument", "is_finite_number", "is_integer"]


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


# -- the public API's argument checks --------------------------------------------------
#: What a scalar annotation accepts, and how the refusal describes it.
_SCALARS: dict[str, tuple[Callable[[object], bool], str]] = {
    "float": (is_finite_number, "a finite number"),
    "int": (is_integer, "an integer"),
    "bool": (lambda v: isinstance(v, bool) or type(v).__name__ == "bool_", "True or False"),
    "str": (lambda v: isinstance(v, str), "a string"),
    "Path": (lambda v: isinstance(v, str | os.PathLike), "a path"),
    "os.PathLike": (lambda v: isinstance(v, str | os.PathLike), "a path"),
}
#: Sequences of scalars: ``Sequence[float]``, ``tuple[str, ...]``, ``tuple[float, float]``.
_SEQUENCE = re.compile(r"^(?:Sequence|tuple|list)\[(float|int|str)(?:, (?:\.\.\.|\1))*\]$")


def _is_sequence_of(check: Callable[[object], bool], length: int | None
                    ) -> Callable[[object], bool]:
    def accepts(value: object) -> bool:
        if isinstance(value, str | bytes | dict) or not hasattr(value, "__iter__"):
            return False
        try:
            items = list(value)  # type: ignore[call-overload]
        except TypeError:
            return False
        return (length is None or len(items) == length) and all(check(v) for v in items)

    return accepts


def _member_check(text: str, namespace: dict, unresolved: list[str] | None = None
                  ) -> tuple[Callable[[object], bool], str] | None:
    """How one member of an annotation (``float``, ``Sequence[float]``, ``CampaignSpec``,
    ``Callable[...]``) accepts a value, or None when it cannot be checked here (a class
    name not found yet is added to ``unresolved``)."""
    text = text.strip()
    if text in _SCALARS:
        return _SCALARS[text]
    if text.startswith("Callable"):
        return callable, "a callable"
    if text.startswith("dict["):
        return (lambda v: isinstance(v, dict)), "a dict"
    m = _SEQUENCE.match(text)
    if m:
        check, what = _SCALARS[m.group(1)]
        length = None if "..." in text or not text.startswith("tuple") else text.count(",") + 1
        noun = f"{length} " if length else ""
        return _is_sequence_of(check, length), f"a sequence of {noun}{what.split(' ', 1)[1]}s"
    if text.isidentifier():
        cls = namespace.get(text)
        if cls is None:
            cls = _flexlv_class(text)
        if isinstance(cls, type):
            article = "an" if text[0] in "AEIOU" else "a"
            return (lambda v, cls=cls: isinstance(v, cls)), f"{article} {text}"
        if cls is None and unresolved is not None:
            unresolved.append(text)
    return None


def _flexlv_class(name: str) -> type | None:
    """The one class of that name in flexlv's imported modules (an annotation naming a
    class its module imports for type checking only), or None if none or several."""
    found = {id(c): c for m in list(sys.modules.values())
             if getattr(m, "__name__", "").startswith("flexlv.")
             and isinstance(c := getattr(m, name, None), type)}
    return next(iter(found.values())) if len(found) == 1 else None


def _annotation_check(annotation: object, namespace: dict,
                      unresolved: list[str] | None = None
                      ) -> tuple[Callable[[object], bool], str] | None:
    """The check of a parameter's annotation (a union of checkable members, None allowed
    where it says so), or None when any member cannot be checked."""
    if not isinstance(annotation, str):
        return None
    members = [m.strip() for m in _split_union(annotation)]
    optional = "None" in members
    checks = [_member_check(m, namespace, unresolved) for m in members if m != "None"]
    if not checks or any(c is None for c in checks):
        return None
    tests = [c[0] for c in checks if c is not None]
    words = [c[1] for c in checks if c is not None] + (["None"] if optional else [])

    def accepts(value: object) -> bool:
        return (optional and value is None) or any(t(value) for t in tests)

    return accepts, " or ".join(dict.fromkeys(words))


def _split_union(text: str) -> list[str]:
    """``a | b[c | d] | e`` -> ``[a, b[c | d], e]`` (bars inside brackets kept)."""
    parts, depth, start = [], 0, 0
    for i, c in enumerate(text):
        depth += (c == "[") - (c == "]")
        if c == "|" and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return parts


def checked_arguments(fn: Callable | None = None, *, minimum: dict[str, int] | None = None
                      ) -> Callable:
    """Decorator of a public function: every argument whose annotation says what it must be
    (a number, an integer, a flag, a string or path, a sequence of those, a flexlv value
    such as ``CampaignSpec``, a callable, or None where allowed) is checked before the
    function runs, and a wrong one refused with its name: ``workers="2"`` ->
    ``FlexlvInputError("workers: expected an integer >= 1, got '2'")``, not a
    ``TypeError`` from deep inside. Arguments annotated otherwise (arrays, python-control
    systems, unannotated) are left to the function.

    Parameters
    ----------
    fn : callable
        The function (the decorator may be used bare or called with ``minimum``).
    minimum : dict of str -> int, optional
        Smallest value of integer arguments, by name (counts: ``{"workers": 1}``).
    """
    if fn is None:
        return functools.partial(checked_arguments, minimum=minimum)
    signature = inspect.signature(fn)
    bounds = dict(minimum or {})
    checks: dict[str, tuple[Callable[[object], bool], str]] | None = None

    def build(unresolved: list[str] | None = None
              ) -> dict[str, tuple[Callable[[object], bool], str]]:
        # at call time: the annotations name classes imported after the decorator ran
        out = {}
        for name, par in signature.parameters.items():
            if par.kind in (par.VAR_POSITIONAL, par.VAR_KEYWORD):
                continue
            check = _annotation_check(par.annotation, fn.__globals__, unresolved)
            if check is not None:
                out[name] = check
        return out

    @functools.wraps(fn)
    def wrapper(*args: object, **kwargs: object) -> object:
        nonlocal checks
        current = checks
        if current is None:
            unresolved: list[str] = []
            current = build(unresolved)
            if not unresolved:  # kept once every class it names is imported
                checks = current
        bound = signature.bind(*args, **kwargs)
        for name, value in bound.arguments.items():
            check = current.get(name)
            if check is None:
                continue
            accepts, what = check
            low = bounds.get(name)
            if not accepts(value) or (low is not None and value is not None and value < low):
                what = f"{what} >= {low}" if low is not None else what
                raise ArgumentError(f"{name}: expected {what}, got {_shown(value)}")
        return fn(*args, **kwargs)

    def argument_checks() -> dict[str, tuple[Callable[[object], bool], str]]:
        """``{name: (accepts, description)}`` of the checked arguments."""
        return build()

    wrapper.argument_checks = argument_checks  # type: ignore[attr-defined]
    wrapper.argument_minimum = dict(bounds)  # type: ignore[attr-defined]
    return wrapper


def _shown(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
