"""The public API refuses a wrongly typed argument by its name, before any work (issue 30,
item 6): every function ``import flexlv`` offers checks the arguments its annotations
describe (``flexlv.validation.checked_arguments``) and a wrong one raises
``FlexlvInputError("<name>: expected <what>, got <value>")``, not a ``TypeError`` or an
``AttributeError`` from deep inside.

The property test draws, for every public function and every checked argument, values of
every kind (text, integers, floats with nan and infinities, flags, None, lists, dicts,
objects) that the argument's declared kind does not admit, passes them with valid values
of the right kind for the other required arguments (and a bare ``object()`` for those
nothing checks), and requires the named refusal: so the check must come before the body
runs, which would otherwise stumble on the ``object()``.
"""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import flexlv
from flexlv.errors import FlexlvInputError

#: Public functions without arguments, or whose arguments no annotation can describe:
#: ``no_filter()`` takes none; ``cascade(*filters)`` checks its filters itself.
UNCHECKED_FUNCTIONS = {"no_filter", "cascade"}
#: Arguments left to the function, and why: arrays (any array-like is taken and converted)
#: and python-control systems (their own type checks), and a scheduler that may be an
#: address or a ``distributed.Client``; the windows of a certificate (an array-like of
#: (start, end) pairs, checked by the function).
UNCHECKED_ARGUMENTS = {
    ("certify_ltv", "windows_s"),
    ("classify_flight", "times"), ("classify_flight", "states"),
    ("linearize_trajectory", "times"), ("linearize_point", "allocation"),
    ("linearize_point", "x0"), ("linearize_point", "u0"), ("loop_margins", "L"),
    ("loop_margins", "omega"), ("disk_margin", "L"), ("disk_margin", "omega"),
    ("coupling_study", "damping_times"), ("run_campaign", "scheduler"),
    ("robustness_threshold", "scheduler"), ("worst_case_search", "scheduler"),
    ("prepare_vehicle", "designer"),  # a callable: called only when a design is missing
}


def public_functions() -> list[tuple[str, object]]:
    return [(name, getattr(flexlv, name)) for name in flexlv.PUBLIC_API
            if inspect.isfunction(getattr(flexlv, name))]


def test_every_public_function_checks_every_argument_it_describes() -> None:
    """Every public function is decorated, and every argument is checked except those
    listed above with their reason."""
    for name, fn in public_functions():
        if name in UNCHECKED_FUNCTIONS:
            assert not hasattr(fn, "argument_checks") or not fn.argument_checks()
            continue
        assert hasattr(fn, "argument_checks"), name
        checks = fn.argument_checks()
        for arg in inspect.signature(fn).parameters:
            if (name, arg) in UNCHECKED_ARGUMENTS:
                assert arg not in checks, (name, arg)
            else:
                assert arg in checks, (name, arg)


def _instance(cls: type) -> object:
    """An instance of ``cls`` made without running its constructor (the body it would be
    passed to never runs in these tests)."""
    if issubclass(cls, tuple) and hasattr(cls, "_fields"):
        return cls._make([None] * len(cls._fields))
    return object.__new__(cls)


def _valid(accepts, low: int | None) -> object:
    """A value of the argument's declared kind."""
    from flexlv.model.build import VehicleParams

    plain = [max(1, low or 1), 1.0, True, "falcon9", [1.0, 2.0], ["pitch"], (1.0, 1.0), {},
             print]
    for value in plain:
        if accepts(value):
            return value
    classes = [c for c in (*vars(flexlv).values(), VehicleParams) if isinstance(c, type)
               and c.__module__.startswith("flexlv.") and not issubclass(c, BaseException)]
    for cls in classes:
        value = _instance(cls)
        if accepts(value):
            return value
    raise AssertionError("no valid value for the argument")


CASES = [(name, arg) for name, fn in public_functions() if name not in UNCHECKED_FUNCTIONS
         for arg in fn.argument_checks()]

ANY_VALUE = st.one_of(
    st.text(max_size=8), st.integers(-10**20, 10**20), st.booleans(), st.none(),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([math.nan, math.inf]),
    st.lists(st.one_of(st.integers(), st.text(max_size=3), st.floats()), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
    st.builds(object), st.just(np.float64(2.5)), st.just(np.int64(3)), st.just(b"bytes"))


@pytest.mark.parametrize(("name", "arg"), CASES, ids=[f"{n}.{a}" for n, a in CASES])
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(value=ANY_VALUE)
def test_a_wrong_argument_is_refused_by_name_before_any_work(name, arg, value) -> None:
    fn = getattr(flexlv, name)
    checks = fn.argument_checks()
    accepts, _ = checks[arg]
    low = fn.argument_minimum.get(arg)
    admitted = accepts(value) and not (low is not None and value is not None and value < low)
    if admitted:
        return  # a value of the declared kind: not this property's case
    kwargs = {}
    for p in inspect.signature(fn).parameters.values():
        if p.name == arg or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            continue
        if p.default is p.empty:
            kwargs[p.name] = (_valid(checks[p.name][0], fn.argument_minimum.get(p.name))
                              if p.name in checks else object())
    kwargs[arg] = value
    with pytest.raises(FlexlvInputError) as info:
        fn(**kwargs)
    assert str(info.value).startswith(f"{arg}: expected "), str(info.value)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(("call", "message"), [
    (lambda: flexlv.notch("3", 10.0, 1.2), "center_rad_s: expected a finite number, got '3'"),
    (lambda: flexlv.notch(math.nan, 10.0, 1.2), "center_rad_s: expected a finite number"),
    (lambda: flexlv.notch(True, 10.0, 1.2), "center_rad_s: expected a finite number"),
    (lambda: flexlv.elliptic_lowpass(order=2.0), "order: expected an integer >= 1, got 2.0"),
    (lambda: flexlv.elliptic_lowpass(order=0), "order: expected an integer >= 1, got 0"),
    (lambda: flexlv.analyze("falcon9", axes="pitch"),
     "axes: expected a sequence of strings, got 'pitch'"),
    (lambda: flexlv.engine_out_table(times_s=[0.0, "a"]),
     "times_s: expected a sequence of finite numbers"),
    (lambda: flexlv.simulate("falcon9", options={"t_final": 3.0}),
     "options: expected a SimulationOptions or None"),
    (lambda: flexlv.requirement_table("falcon9", "elliptic",
                                      _instance(flexlv.TrajectoryLinearization),
                                      gain_scale=(1.0,)),
     "gain_scale: expected a sequence of 2 finite numbers"),
])
def test_the_refusals_say_what_was_expected(call, message) -> None:
    with pytest.raises(FlexlvInputError) as info:
        call()
    assert str(info.value).startswith(message), str(info.value)


def test_values_of_the_declared_kind_pass_the_checks() -> None:
    """numpy scalars are numbers and integers, paths are paths, a tuple or an array is a
    sequence: the checks refuse only what the function cannot take."""
    checks = flexlv.notch_from_modes.argument_checks()
    assert checks["frequencies_rad_s"][0](np.array([10.0, 20.0]))
    assert checks["depth_db"][0](np.float64(3.0)) and checks["depth_db"][0](3)
    assert flexlv.elliptic_lowpass.argument_checks()["order"][0](np.int64(3))
    from pathlib import Path

    assert flexlv.load_vehicle.argument_checks()["name_or_path"][0](Path("x.toml"))
    f = flexlv.notch(np.float64(30.0), np.int64(20), 1.2)  # runs: numpy scalars taken
    assert f.name
