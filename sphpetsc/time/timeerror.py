"""Local time-error estimate and step control of the implicit solver (``-seepage_rtol``).

After a converged step the solution is compared with an explicit extrapolation (predictor)
of the accepted states before it, the predictor-corrector estimate of Gresho and Sani (and of
PETSc's TSAdapt for its implicit methods). With :math:`h^{n+1}` the implicit solution and
:math:`h^P` the predictor,

* backward Euler (order 1): :math:`h^P` is linear through :math:`h^{n-1}, h^n`; its error is
  :math:`w\\,h''` with :math:`w = \\Delta t(\\Delta t + \\Delta t_{n-1})/2`, that of backward
  Euler :math:`-c\\,h''` with :math:`c = \\Delta t^2/2`;
* Crank-Nicolson (order 2): :math:`h^P` is quadratic through :math:`h^{n-2}, h^{n-1}, h^n`;
  :math:`w = \\Delta t(\\Delta t + \\Delta t_{n-1})(\\Delta t + \\Delta t_{n-1} +
  \\Delta t_{n-2})/6` times :math:`h'''`, :math:`c = \\Delta t^3/12`;

so that the local error of the step is

.. math:: e_i = \\frac{c}{w + c}\\,|h^{n+1}_i - h^P_i|.

The step is accepted when

.. math:: E = \\frac{\\max_i e_i}{a + r R} \\le 1,

with ``a`` = ``-seepage_atol`` (m, default 0), ``r`` = ``-seepage_rtol`` (default 1e-2) and
:math:`R` the range of the head over the particles (prescribed heads included): the local
error of every step is at most ``r`` of the head range (error per step, as PETSc's TSAdapt and
most ODE codes control it). ``-seepage_rtol 0`` (with ``-seepage_atol 0``) leaves the steps to
the iteration count; the error is then estimated and reported only. What the default gives
(docs/time-accuracy.md): backward Euler 1.1 % of the head range on Example 1 and 4.2 % on
Tracy's box at t = 0.5 day (8.7 % without control); Crank-Nicolson (``-ts_type cn``) 0.11 %
and 0.24 %.
The next step is :math:`\\Delta t\\,\\min(f_{max}, 0.9 E^{-1/(p+1)})`, a rejected one is
retried with :math:`\\max(f_{min}, 0.9 E^{-1/(p+1)})\\,\\Delta t`.

Error per unit step (the tolerance scaled by :math:`\\Delta t/T`, so that the local errors
sum to at most the tolerance) was measured and refused: on Example 1 (dx 0.05 m, backward
Euler) it needed 549 steps for a time error of 1.06 % of the head range, where error per step
at ``r`` = 1e-2 needed 34 steps for 0.95 % (head range over the moving particles then). Diffusion damps the early errors that it spends its
steps on. The global error of error-per-step control falls more slowly than the tolerance (for
backward Euler about as its square root): docs/time-accuracy.md.

``-seepage_accuracy A`` asks for the global error instead: it sets ``r`` from the measured law
:math:`e \\le c\\sqrt{r}` (:func:`accuracy_rtol`, :data:`ACCURACY_LAW`), so that the error at
the output times is at most A on the transients measured (Tracy's box, Example 1, the
Example 3 dam: docs/time-accuracy.md); halving A halves it.

Fixed, held and image particles are not counted (their head is set, not integrated). Until enough
states are accepted (the first step) there is no estimate: that step is controlled by the
iteration count alone, and counted. A restart resumes the accepted states, so that it takes
the steps the uninterrupted run took.
"""

from __future__ import annotations

import math

import numpy as np
from mpi4py import MPI

__all__ = ["TimeErrorControl", "accuracy_rtol", "accuracy_tolerances"]

#: growth and cut limits of the error-based step factor, and its safety factor
F_MAX, F_MIN, SAFETY = 5.0, 0.2, 0.9

#: measured global time error e (fraction of the head range) of error-per-step control at
#: tolerance r, as e <= c sqrt(r) (docs/time-accuracy.md): backward Euler, rtol 1e-4 ... 1e-2,
#: c = 0.42-0.59 on Tracy's box and 0.11-0.15 on Example 1; Crank-Nicolson, rtol 1e-4 ... 1e-1,
#: 0.015-0.026 on Tracy's box and 0.002-0.021 on Example 1. The largest of each, rounded up,
#: is the law -seepage_accuracy inverts.
ACCURACY_LAW = {1: 0.6, 2: 0.026}
#: the largest tolerance the law was measured at, per order. Crank-Nicolson above 1e-1: the
#: error stops growing with r (0.47-0.62 % of the range on Tracy's box at r = 0.1 ... 1): the
#: step growth limit F_MAX, not the error, then sets the steps, and a looser request is met
#: with a smaller error than asked
ACCURACY_RTOL_MAX = {1: 1e-2, 2: 1e-1}


def accuracy_rtol(accuracy: float, order: int) -> float:
    """The ``-seepage_rtol`` that ``-seepage_accuracy`` ``accuracy`` asks for: the global
    time error (fraction of the head range) that the measured law e = c sqrt(rtol) of the
    integrator's ``order`` bounds, :math:`r = (A/c)^2`, at most ``ACCURACY_RTOL_MAX[order]``.
    Where the law's constant is smaller (Example 1: 4 times) the run is more accurate than
    asked."""
    return min(ACCURACY_RTOL_MAX[order], (accuracy / ACCURACY_LAW[order]) ** 2)


def accuracy_tolerances(accuracy: float, order: int, steady: bool) -> tuple[float, float]:
    """(rtol, atol) for ``-seepage_accuracy`` ``accuracy``: :func:`accuracy_rtol` and 0;
    refused with ``-seepage_rtol``/``-seepage_atol`` on the command line, or for a steady
    solve (which has no time error)."""
    from ..app import options
    from ..errors import InputError

    if options.given("rtol") or options.given("atol"):
        raise InputError("-seepage_accuracy sets -seepage_rtol (and -seepage_atol 0): "
                         "give one of them")
    if steady:
        raise InputError("-seepage_accuracy is the time error of a march; -seepage_steady "
                         "has none")
    return accuracy_rtol(accuracy, order), 0.0


class TimeErrorControl:
    """Predictor-corrector local time error of an implicit step (collective estimates).

    Parameters
    ----------
    comm
        The particles' communicator.
    rtol, atol
        Relative (to the head range) and absolute (m) tolerance of the local error of a
        step; both 0: no control (the error is still estimated and reported).
    estimate
        Estimate the error when it is not controlled (off: a steady solve).
    order
        1 (backward Euler, any theta != 1/2) or 2 (Crank-Nicolson).
    """

    def __init__(self, comm, rtol: float, atol: float, order: int, *, estimate: bool = True,
                 accuracy: float | None = None):
        self.comm, self.rtol, self.atol, self.order = comm, float(rtol), float(atol), order
        #: the global accuracy asked for (-seepage_accuracy) that set rtol, or None
        self.accuracy = accuracy
        #: the steps follow the estimate; without control it is only measured and reported
        self.control = self.rtol > 0.0 or self.atol > 0.0
        self.enabled = estimate or self.control
        self.worst_rel = 0.0  # the largest local error estimate over the head range
        self.history: list[tuple[float, np.ndarray]] = []
        #: accepted steps without an estimate; the sum of the estimated local errors (m) and
        #: the largest E of the accepted steps
        self.unestimated = 0
        self.error_sum = 0.0
        self.worst = 0.0
        self.last: tuple[float, float, int] | None = None  # (E, max e, order used)
        #: the step the error allowed after the last step that was not clipped to an output
        #: time (a clipped step's own estimate cannot grow the next step beyond it)
        self.cap: float | None = None

    def start(self, t: float, h: np.ndarray) -> None:
        """The state the run starts from: the predictor's first point."""
        self.history = [(t, h.copy())]

    def estimate(self, t_new: float, h_new: np.ndarray, moving: np.ndarray,
                 real: np.ndarray):
        """(E, max local error in m, order used, max error / head range) of the step to
        ``t_new``, or None when too few states were accepted (collective). The error is taken
        over the ``moving`` particles, the head range over the ``real`` ones (prescribed heads
        included; the largest |h| where the range is 0)."""
        if not self.enabled or len(self.history) < 2:
            self.last = None
            return None
        order = 2 if self.order == 2 and len(self.history) >= 3 else 1
        (t0, h0), (t1, h1) = self.history[-1], self.history[-2]
        dt, dt1 = t_new - t0, t0 - t1
        if order == 1:
            pred = h0 + dt * (h0 - h1) / dt1
            w, c = dt * (dt + dt1) / 2.0, dt * dt / 2.0
        else:
            t2, h2 = self.history[-3]
            # Lagrange extrapolation through (t2, h2), (t1, h1), (t0, h0) to t_new
            l0 = (t_new - t1) * (t_new - t2) / ((t0 - t1) * (t0 - t2))
            l1 = (t_new - t0) * (t_new - t2) / ((t1 - t0) * (t1 - t2))
            l2 = (t_new - t0) * (t_new - t1) / ((t2 - t0) * (t2 - t1))
            pred = l0 * h0 + l1 * h1 + l2 * h2
            w = dt * (t_new - t1) * (t_new - t2) / 6.0
            c = dt ** 3 / 12.0
        e = (c / (w + c)) * np.abs(h_new[moving] - pred[moving])
        hr = h_new[real]
        loc = np.array([e.max(initial=0.0), hr.max(initial=-math.inf),
                        -hr.min(initial=math.inf), np.abs(hr).max(initial=0.0)])
        out = np.empty_like(loc)  # (buffer reduction: the object allreduce of an array with
        self.comm.Allreduce(loc, out, op=MPI.MAX)  # MAX raises on rank 0 and hangs the rest)
        e_max, h_hi, neg_lo, h_abs = out
        span = max(h_hi + neg_lo, 0.0) if math.isfinite(h_hi + neg_lo) else 0.0
        span = span if span > 0 else h_abs
        scale = self.atol + self.rtol * span
        E = e_max / scale if scale > 0 else (0.0 if e_max == 0 else math.inf)
        self.last = (float(E), float(e_max), order, e_max / span if span > 0 else 0.0)
        return self.last

    def factor(self, E: float, order: int, *, rejected: bool) -> float:
        """The step factor for the error ratio E (rejected: the retry's; else the next's)."""
        f = SAFETY * E ** (-1.0 / (order + 1)) if E > 0 else F_MAX
        return max(F_MIN, min(f, 1.0)) if rejected else max(F_MIN, min(f, F_MAX))

    def next_step(self, dt: float, E: float, order: int, *, clipped: bool) -> float:
        """The step the error allows after an accepted step of length ``dt`` with error ratio
        ``E``. After a step shortened to reach an output time the proposal is also bounded by
        the one of the last full step: the short step's small error would otherwise let the
        next step grow past what the full steps measured (on Example 6, with outputs every
        minute, one step in three was rejected at 1.0-1.8 times the tolerance)."""
        nxt = dt * self.factor(E, order, rejected=False)
        if clipped and self.cap is not None:
            return min(nxt, self.cap)
        self.cap = nxt
        return nxt

    def accept(self, t: float, h: np.ndarray) -> None:
        """Record an accepted state (and book its estimate)."""
        if self.last is None:
            self.unestimated += 1
        else:
            if self.control:
                self.worst = max(self.worst, self.last[0])
            self.worst_rel = max(self.worst_rel, self.last[3])
            self.error_sum += self.last[1]
        self.history.append((t, h.copy()))
        del self.history[:-3]

    def checkpoint(self) -> tuple[dict, dict]:
        """What a restart needs to take the same steps: the accepted states the predictor
        uses (per-particle arrays) and the counters."""
        state = {"t": [t for t, _h in self.history], "error_sum": self.error_sum,
                 "worst": self.worst, "worst_rel": self.worst_rel,
                 "unestimated": self.unestimated, "cap": self.cap}
        return state, {f"terr_h{i}": h for i, (_t, h) in enumerate(self.history)}

    def restore(self, state: dict, arrays) -> None:
        """Resume from :meth:`checkpoint` data (``arrays``: per-particle, this rank's)."""
        self.history = [(float(t), np.array(arrays[f"terr_h{i}"], dtype=float))
                        for i, t in enumerate(state["t"])]
        self.error_sum, self.worst = float(state["error_sum"]), float(state["worst"])
        self.worst_rel = float(state["worst_rel"])
        self.unestimated = int(state["unestimated"])
        self.cap = state.get("cap")

    def summary(self) -> dict:
        return {"controlled": self.control, "rtol": self.rtol, "atol": self.atol,
                "accuracy": self.accuracy,
                "order": self.order, "estimated_error_sum": self.error_sum,
                "largest_ratio": self.worst, "largest_local_error_rel": self.worst_rel,
                "steps_without_estimate": self.unestimated}
