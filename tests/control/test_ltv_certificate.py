"""The LTV certificate (issue 34, Done-when item 1): on a constructed time-varying system
whose frozen-time eigenvalues are all stable but which is unstable, the frozen-time verdict
says stable, the certificate says not certified, and the exact solution grows; on a
stable system with a known Lyapunov function it certifies that function's decay rate.

Vinograd's system (docs/theory.md, "LTV certificate"): eigenvalues -0.25 +- 0.66i at every
t, solution e^(t/2) (cos t, -sin t). Its Lyapunov function for the rate -1/2 exists
(|x|^2 in the frame rotating with the solution), so the certificate's best rate and its
growth bound over one period, e^pi, are exact: checked to the bisection's width and to the
sampling of the piecewise-linear system (40 pieces a period: the interpolated system's own
transition matrix is 3.8 % below e^pi; the certificate's bound must stay above it)."""

from __future__ import annotations

import numpy as np
import pytest

from flexlv.control.ltv_certificate import PiecewiseLTV, certify_window

PERIOD = 2.0 * np.pi
KNOTS = np.linspace(0.0, PERIOD, 41)


def vinograd(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    return np.array([[-1.0 + 1.5 * c * c, 1.0 - 1.5 * s * c],
                     [-1.0 - 1.5 * s * c, -1.0 + 1.5 * s * s]])


def test_frozen_stable_but_growing_system_is_not_certified() -> None:
    ltv = PiecewiseLTV(KNOTS, np.stack([vinograd(t) for t in KNOTS]))
    # the frozen-time verdict: stable at every knot (-0.25 1/s, to round-off)
    np.testing.assert_allclose(ltv.frozen_growth_rates(), -0.25, atol=1e-12)
    # the exact solution of the sampled system grows by about e^pi over the period (5 %:
    # linear interpolation between 40 knots shortens the rotating matrices; measured -3.8 %)
    growth = np.linalg.norm(ltv.transition(0.0, PERIOD), 2)
    assert growth == pytest.approx(np.exp(np.pi), rel=0.05) and growth > 1.0
    w = certify_window(ltv, alpha_range=(-1.0, 1.0), tolerance=1e-3, relative_tolerance=0.0)
    assert not w.certified
    assert w.decay_rate_per_s == pytest.approx(-0.5, abs=2e-3)
    # a valid bound, and tight: it cannot be below the true growth
    assert growth * (1.0 - 1e-6) <= w.growth_bound <= 1.05 * np.exp(np.pi)
    assert w.status.startswith("optimal")


def test_stable_system_with_a_known_lyapunov_function_is_certified() -> None:
    """``A = [[-1, a], [-a, -1]]`` with ``a = 3 sin 2t``: V = |x|^2 decays at exactly 2 V
    (the skew part does no work), so the decay rate 1 is certified (and no more: the
    trace of A is -2 at every time)."""
    def stable(t: float) -> np.ndarray:
        a = 3.0 * np.sin(2.0 * t)
        return np.array([[-1.0, a], [-a, -1.0]])

    ltv = PiecewiseLTV(KNOTS, np.stack([stable(t) for t in KNOTS]))
    w = certify_window(ltv, alpha_range=(-1.0, 2.0), tolerance=1e-3, relative_tolerance=0.0)
    assert w.certified
    assert w.decay_rate_per_s == pytest.approx(1.0, abs=2e-3)
    assert w.growth_bound < np.exp(-0.99 * PERIOD)


def test_piecewise_system_is_checked_and_windowed() -> None:
    with pytest.raises(ValueError, match="strictly increasing"):
        PiecewiseLTV(np.array([0.0, 0.0]), np.zeros((2, 1, 1)))
    ltv = PiecewiseLTV(np.array([0.0, 1.0, 2.0]), np.array([[[-1.0]], [[-3.0]], [[-2.0]]]))
    assert ltv.at(0.5)[0, 0] == pytest.approx(-2.0)
    w = ltv.window(0.5, 2.0, knot_step_s=0.25)
    np.testing.assert_allclose(w.times_s, [0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0])
    assert w.A[0, 0, 0] == pytest.approx(-2.0) and w.A[2, 0, 0] == pytest.approx(-3.0)
