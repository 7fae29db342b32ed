"""One step of DOP853 on a small state of Python floats, its arithmetic unrolled.

The strap reference takes one DOP853 step per step of a held input wherever the law is
nonlinear (the anchor's half turn, a strap that builds up, a cone): tens of thousands of
steps of an eight-number state. scipy's `rk_step` forms each stage with NumPy calls on
arrays of eight, whose overhead is most of its cost; here the same tableau (scipy's own
`dop853_coefficients`, so the stages, the weights and the error estimate are those of
`scipy.integrate.DOP853`) is written out as one Python function of floats, generated once
from the tableau's non-zero entries. Measured on the anchor's arc: 28 µs a step against
171 µs for `rk_step` with the same right-hand side (`python scripts/bench_sim.py --only f`
reports the whole reference).

The state is (y_0 … y_{n-1}) of which the first `n_in` feed the right-hand side; the rest
(integrated energies) are only accumulated. `core(t, y_0, …, y_{n_in−1})` returns all n
rates as a tuple.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from scipy.integrate._ivp import dop853_coefficients as _dop853

_NS = _dop853.N_STAGES
#: the stages of a step (f0 is the first; the rates at its end make one more evaluation)
STAGES = _NS


def _source(n_in: int, n: int) -> str:
    A, B, C, E3, E5 = _dop853.A, _dop853.B, _dop853.C, _dop853.E3, _dop853.E5
    ins = [f"u{c}" for c in range(n_in)]
    lines = ["def step(core, t0, y, h, rtol, atol):",
             "    " + ", ".join(f"{v}_0" for v in ins) + " = " + ", ".join(
                 f"y[{c}]" for c in range(n_in)),
             f"    k0 = core(t0, {', '.join(f'{v}_0' for v in ins)})"]
    for i in range(1, _NS):
        terms = [(j, float(A[i, j])) for j in range(i) if A[i, j] != 0.0]
        for c, v in enumerate(ins):
            lines.append(f"    {v}_{i} = {v}_0 + h * (" + " + ".join(
                f"{a!r} * k{j}[{c}]" for j, a in terms) + ")")
        lines.append(f"    k{i} = core(t0 + {float(C[i])!r} * h, {', '.join(f'{v}_{i}' for v in ins)})")
    weights = [(j, float(B[j])) for j in range(_NS) if B[j] != 0.0]
    lines.append("    yn = (" + ", ".join(
        f"y[{c}] + h * (" + " + ".join(f"{b!r} * k{j}[{c}]" for j, b in weights) + ")"
        for c in range(n)) + ",)")
    lines.append(f"    k{_NS} = core(t0 + h, {', '.join(f'yn[{c}]' for c in range(n_in))})")
    # scipy's error norm: err5, err3 per component over the scale atol + max(|y0|, |y1|)·rtol
    lines.append("    e5 = e3 = 0.0")
    for c in range(n):
        lines.append(f"    sc = atol + max(abs(y[{c}]), abs(yn[{c}])) * rtol")
        for name, E in (("5", E5), ("3", E3)):
            lines.append("    q = (" + " + ".join(
                f"{float(E[j])!r} * k{j}[{c}]" for j in range(_NS + 1) if E[j] != 0.0) + ") / sc")
            lines.append(f"    e{name} += q * q")
    lines.append(f"    return k0, yn, k{_NS}, e5, e3")
    return "\n".join(lines) + "\n"


_CACHE: dict[tuple[int, int], Callable] = {}


def _unrolled(n_in: int, n: int) -> Callable:
    fn = _CACHE.get((n_in, n))
    if fn is None:
        namespace: dict = {}
        exec(compile(_source(n_in, n), f"<dop853 step, {n_in} of {n}>", "exec"), namespace)
        fn = _CACHE[(n_in, n)] = namespace["step"]
    return fn


def dop853_step(core: Callable, t0: float, y0, t1: float, rtol: float, atol: float,
                n_in: int = 4):
    """The first step of scipy's `DOP853` from (t0, y0) with first_step = t1 − t0 and
    t_bound = t1, taken as that solver takes it (its tableau, stage times, error norm and
    acceptance test): (f0, y1, f1, norm), the rates at t0, the state and the rates at t1
    (tuples of floats) and the error norm (< 1), if the step reaches t1 and is accepted,
    else None (the solver would shrink it and go on). y0: a sequence of n floats (s, the
    state's units), of which the first n_in enter core(t, y_0, …, y_{n_in−1}) -> n rates."""
    h = t1 - t0
    if t0 + h != t1 or h < 10 * abs(math.nextafter(t0, math.inf) - t0):
        return None
    n = len(y0)
    f0, y1, f1, e5, e3 = _unrolled(n_in, n)(core, t0, y0, h, rtol, atol)
    norm = 0.0 if e5 == 0 and e3 == 0 else abs(h) * e5 / math.sqrt((e5 + 0.01 * e3) * n)
    return (f0, y1, f1, norm) if norm < 1 else None
