"""Time-error control of the implicit solver (-seepage_rtol; sphpetsc/time/timeerror.py).

Measured against exact transients and time-converged runs on the same particles (the
references are Crank-Nicolson at small fixed steps); docs/time-accuracy.md has the tables.
"""

import sys
from pathlib import Path

import numpy as np
import pytest
from petsc4py import PETSc

from sphpetsc.analysis.analytic import example1_pressure_head
from sphpetsc.scene.examples import example1_column
from sphpetsc.time import ImplicitSolver
from sphpetsc.time.timeerror import TimeErrorControl

ROOT = Path(__file__).resolve().parents[1]


def _run(make, rtol, theta=1.0, dt_max=None):
    opts = PETSc.Options()
    opts["seepage_rtol"] = rtol
    try:
        sim = ImplicitSolver(make(), method="newton", theta=theta, dt_max=dt_max,
                             dt0=1e-5 if dt_max else None)
    finally:
        opts.delValue("seepage_rtol")
    return sim, sim.run(None)


def _column():
    return example1_column(q=0.1, dx=0.05, t_end=1.0, n_out=5)


@pytest.fixture(scope="module")
def column_ref():
    sim, _ = _run(_column, 0.0, theta=0.5, dt_max=5e-4)
    return sim.h_final, float(np.ptp(sim.h_final))


def test_predictor_estimate_is_exact_for_a_quadratic_in_time():
    """For h(t) = a + b t + c t^2 backward Euler's local error is c dt^2 (its h'' dt^2 / 2) and
    the estimate recovers it from the linear predictor, for unequal steps too; Crank-Nicolson's
    estimate of a cubic is |h'''| dt^3 / 12."""
    from mpi4py import MPI

    a, b, c, d = 1.0, -2.0, 0.7, 0.3
    ctl = TimeErrorControl(MPI.COMM_SELF, 1e-2, 0.0, 1)
    f = lambda t: np.array([a + b * t + c * t * t])  # noqa: E731
    ctl.start(0.0, f(0.0))
    ctl.accept(0.1, f(0.1))
    dt = 0.25
    # the backward Euler value of a quadratic: exact minus its local error -c dt^2
    h_be = f(0.35) + c * dt * dt
    E, e, order, _rel = ctl.estimate(0.35, h_be, np.array([True]), np.array([True]))
    assert order == 1 and e == pytest.approx(c * dt * dt, rel=1e-12)
    ctl = TimeErrorControl(MPI.COMM_SELF, 1e-2, 0.0, 2)
    g = lambda t: np.array([a + b * t + c * t * t + d * t ** 3])  # noqa: E731
    ctl.start(0.0, g(0.0))
    for t in (0.1, 0.25):
        ctl.accept(t, g(t))
    dt = 0.2
    h_cn = g(0.45) + 6 * d * dt ** 3 / 12  # trapezoidal local error -(dt^3/12) h'''
    E, e, order, _rel = ctl.estimate(0.45, h_cn, np.array([True]), np.array([True]))
    assert order == 2 and e == pytest.approx(6 * d * dt ** 3 / 12, rel=1e-10)


def test_tighter_tolerances_give_smaller_time_errors_on_example1(column_ref):
    """Backward Euler on Example 1: each tenfold tightening of rtol lowers the time error by
    more than 1.5x and costs steps (error per step: the global error of a first-order method
    falls more slowly than the tolerance; a halving can gain as little as 6 %: 0.64 -> 0.61 %
    from 5e-3 to 2.5e-3); the control-free run reports its estimate; rtol 1e-3 keeps the time
    error below 1 % of the head range (1e-2 does not: 1.1 %)."""
    h_ref, span = column_ref
    errs, steps = [], []
    for rtol in (1e-2, 1e-3, 1e-4):
        sim, s = _run(_column, rtol)
        errs.append(np.abs(sim.h_final - h_ref).max() / span)
        steps.append(s["steps"])
        te = s["time_error"]
        assert te["controlled"] and te["largest_ratio"] <= 1.0
        assert te["largest_local_error_rel"] <= rtol * (1 + 1e-12)
    # measured 1.11 %, 0.43 %, 0.15 % of the head range in 34, 86, 248 steps
    assert errs[1] < 1e-2
    assert errs[1] < errs[0] / 1.5 and errs[2] < errs[1] / 1.5
    assert steps[0] < steps[1] < steps[2]
    sim, s = _run(_column, 0.0)
    te = s["time_error"]
    assert not te["controlled"] and te["largest_local_error_rel"] > 1e-2
    assert np.abs(sim.h_final - h_ref).max() / span > errs[0]


@pytest.fixture(scope="module")
def tracy_ref():
    """The Tracy (2006) box of cases/tracy_2d.py (dx 0.76 m, t = 0.5 day), its time-converged
    Crank-Nicolson run (dt <= 1e-3 day): (tracy2006, scene maker, run, soil mask, |h_r|)."""
    sys.path[:0] = [str(ROOT / "cases"), str(ROOT / "bench")]
    try:
        import tracy2006 as X
        import tracy_2d as T
    finally:
        del sys.path[:2]
    make = lambda: T.scene(dx=0.76, t_end=0.5, n_out=1)  # noqa: E731
    ref, _ = _run(make, 0.0, theta=0.5, dt_max=1e-3)
    return X, make, ref, ~ref.pb.mirror & ~ref.pb.fixed, -T.H_R


def test_crank_nicolson_meets_the_tolerance_on_the_tracy_box(tracy_ref):
    """The Tracy (2006) box at t = 0.5 day, dx 0.76 m: with rtol 1e-2, Crank-Nicolson's time
    error is below 0.5 % of the head range (measured 0.20 %) and its total error equals the
    space error of the time-converged run to 0.5 % (the uncontrolled first step of a tenth of
    the output interval cost 2.6 %)."""
    X, make, ref, soil, span = tracy_ref
    sim, s = _run(make, 1e-2, theta=0.5)
    x = ref.p.x[soil]
    exact = X.head(x[:, 0], x[:, 1], 0.5)
    e_time = np.abs(sim.h_final[soil] - ref.h_final[soil]).max() / span
    e_space = np.abs(ref.h_final[soil] - exact).max() / span
    e_total = np.abs(sim.h_final[soil] - exact).max() / span
    assert e_time < 5e-3
    assert abs(e_total - e_space) < 5e-3
    assert s["water_balance_error"] < 1e-8
    uncontrolled, s0 = _run(make, 0.0, theta=0.5)
    assert np.abs(uncontrolled.h_final[soil] - ref.h_final[soil]).max() / span > 2 * e_time


def _run_accuracy(make, accuracy, theta=1.0):
    opts = PETSc.Options()
    opts["seepage_accuracy"] = accuracy
    try:
        sim = ImplicitSolver(make(), method="newton", theta=theta)
    finally:
        opts.delValue("seepage_accuracy")
    return sim, sim.run(None)


def test_requested_accuracy_is_met_and_halving_it_halves_the_error(column_ref):
    """-seepage_accuracy A on Example 1 (backward Euler): the time error against the
    time-converged run is at most A, and halving A halves it (to within 0.25 ... 0.7: the law
    behind it is e = c sqrt(rtol), rtol = (A/c)^2, so e is proportional to A; measured ratios
    in docs/time-accuracy.md). The summary books the request and the tolerance it set."""
    h_ref, span = column_ref
    errs = []
    for acc in (2e-2, 1e-2):
        sim, s = _run_accuracy(_column, acc)
        errs.append(np.abs(sim.h_final - h_ref).max() / span)
        assert errs[-1] <= acc, (acc, errs[-1])
        te = s["time_error"]
        assert te["accuracy"] == acc and te["rtol"] == pytest.approx((acc / 0.6) ** 2)
    assert 0.25 <= errs[1] / errs[0] <= 0.7, errs


def test_accuracy_and_rtol_together_are_refused():
    from sphpetsc.errors import InputError

    opts = PETSc.Options()
    opts["seepage_accuracy"] = 1e-2
    opts["seepage_rtol"] = 1e-3
    try:
        with pytest.raises(InputError, match="give one of them"):
            ImplicitSolver(_column(), method="newton")
    finally:
        opts.delValue("seepage_accuracy")
        opts.delValue("seepage_rtol")


def test_crank_nicolson_accuracy_request_is_met_within_a_factor_two(tracy_ref):
    """-seepage_accuracy A with Crank-Nicolson on the Tracy (2006) box (dx 0.76 m, t = 0.5 day):
    rtol = (A/0.026)^2, up to 1e-1 (measured in docs/time-accuracy.md: the law holds as a bound
    to rtol 1e-1); the time error is between A/2 and A (measured 0.31 % at A = 0.5 %, 0.20 % at
    0.25 %: before the cap was raised from 1e-2 the first request got 0.21 %, 0.04 of A)."""
    _, make, ref, soil, span = tracy_ref
    for acc in (5e-3, 2.5e-3):
        sim, s = _run_accuracy(make, acc, theta=0.5)
        e = np.abs(sim.h_final[soil] - ref.h_final[soil]).max() / span
        assert s["time_error"]["rtol"] == pytest.approx((acc / 0.026) ** 2)
        assert acc / 2 <= e <= acc, (acc, e)
