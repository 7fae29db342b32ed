"""Reading and checking a recorded trace: time, angular velocity or angle, applied torque.

A trace is a CSV file with a header row. Recognised columns (any others are ignored;
the first name in each list that is present is used)::

    time      t, time                             s (default), ms
    omega     omega, w, angular_velocity, speed   rad/s (default), rpm, deg/s, rev/s
    theta     theta, angle                        rad (default), deg, rev
    torque    tau_user, tau, torque               N m (default; also Nm, N*m, N·m)

and, read only for a strap fit (``strap=True``)::

    force     F_user, force_user, handle_force, force   N (default), kN
    tension   strap_tension, tension                    N (default), kN
    x         x_handle, handle_x, handle_position       m (default), cm, mm

A unit may follow the name in brackets or parentheses (``t [s]``, ``omega (rpm)``);
values are converted to SI. So `trajectory.csv` from ``flywheel-mj simulate`` reads as
it is (in strap mode too). Lines starting with ``#`` are comments. Time must increase
strictly; every value used must be finite. The rigid fit needs omega or theta; a strap
fit needs the force and at least one of tension, x, omega, theta.
"""

from __future__ import annotations

import csv
import math
import re
from array import array
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..params import ParameterError

ROLES = {
    "t": ("t", "time"),
    "omega": ("omega", "w", "angular_velocity", "speed"),
    "theta": ("theta", "angle"),
    "tau": ("tau_user", "tau", "torque"),
}
UNITS = {
    "t": {"s": 1.0, "sec": 1.0, "ms": 1e-3},
    "omega": {"rad/s": 1.0, "rpm": 2 * math.pi / 60, "deg/s": math.pi / 180, "rev/s": 2 * math.pi},
    "theta": {"rad": 1.0, "deg": math.pi / 180, "rev": 2 * math.pi},
    "tau": {"nm": 1.0},
    "force": {"n": 1.0, "kn": 1e3},
    "tension": {"n": 1.0, "kn": 1e3},
    "x": {"m": 1.0, "cm": 1e-2, "mm": 1e-3},
}
#: Columns read for a strap fit only (the rigid fit's reading is unchanged by them).
STRAP_ROLES = {
    "force": ("f_user", "force_user", "handle_force", "force"),
    "tension": ("strap_tension", "tension"),
    "x": ("x_handle", "handle_x", "handle_position"),
}
#: How each role's first column name is spelled in messages.
_SHOWN = {"t": "t", "omega": "omega", "theta": "theta", "tau": "tau_user", "force": "F_user",
          "tension": "strap_tension", "x": "x_handle"}
#: A header cell: a name, then optionally its unit in brackets or parentheses (``t [ms]``).
HEADER = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(?:[\[(]\s*([^\])]*?)\s*[\])])?\s*$")


@dataclass(frozen=True, eq=False)
class Trace:
    """A recorded run, SI units, arrays of shape (n,); omega, theta or tau may be None."""

    t: np.ndarray                  #: s, strictly increasing
    omega: np.ndarray | None       #: rad/s
    theta: np.ndarray | None       #: rad
    tau: np.ndarray | None         #: applied torque τ_user, N m
    source: str = "<arrays>"
    columns: tuple = ()            #: (role, header as written) of the columns used
    force: np.ndarray | None = None    #: strap mode: the user's force on the handle F_user, N
    tension: np.ndarray | None = None  #: strap mode: strap tension, N
    x: np.ndarray | None = None        #: strap mode: handle position (0 at home), m

    @property
    def n(self) -> int:
        return int(self.t.size)

    @property
    def sampling_rate(self) -> float:
        """Samples per second, Hz: 1 / the median sample interval."""
        return float(1.0 / np.median(np.diff(self.t)))

    @property
    def has_torque(self) -> bool:
        """True when a torque column is present and not identically zero."""
        return self.tau is not None and bool(np.any(self.tau != 0.0))

    def signal(self, which: str = "auto") -> str:
        """The signal to fit: "omega" or "theta" ("auto": omega if present, else theta)."""
        if which == "auto":
            if self.omega is None and self.theta is None:
                raise ParameterError(f"trace {self.source}: no omega or theta column (the rigid fit "
                                     "needs one; strap_tension and x_handle are for a strap fit)")
            return "omega" if self.omega is not None else "theta"
        if which not in ("omega", "theta"):
            raise ParameterError(f"signal must be auto, omega or theta (got {which!r})")
        if getattr(self, which) is None:
            raise ParameterError(f"signal = {which}: the trace {self.source} has no {which} column")
        return which


#: Characters of a file's text that a message quotes at most (a header cell, a unit, a cell).
QUOTE_CHARS = 40


def quoted(text: str, limit: int = QUOTE_CHARS) -> str:
    """`text` as a message quotes it: repr() of at most `limit` characters, and how long it
    is when it was cut, so that a line of garbage does not become the message."""
    if len(text) <= limit:
        return repr(text)
    return f"{text[:limit]!r}… ({len(text)} characters)"


def unit_factor(role: str, header: str, unit: str | None) -> float:
    if unit is None or unit == "":
        return 1.0
    key = unit.strip().lower().replace("·", "").replace("*", "").replace(" ", "")
    table = UNITS[role]
    if key not in table:
        shown = {"tau": "N m", "force": "N, kN", "tension": "N, kN"}.get(role, ", ".join(table))
        raise ParameterError(f"column {quoted(header)}: unit {quoted(unit)} not understood (accepted for {role}: {shown})")
    return table[key]


def _locate(header: list[str], source: str, strap: bool = False) -> dict[str, tuple[int, float, str]]:
    found: dict[str, tuple[int, float, str]] = {}
    parsed = []
    for h in header:
        m = HEADER.match(h)
        parsed.append((m.group(1).lower(), m.group(2)) if m else (h.strip().lower(), None))
    roles = {**ROLES, **STRAP_ROLES} if strap else ROLES
    for role, names in roles.items():
        for name in names:
            hits = [i for i, (n, _) in enumerate(parsed) if n == name]
            if hits:
                i = hits[0]
                found[role] = (i, unit_factor(role, header[i], parsed[i][1]), header[i])
                break
    if "t" not in found:
        raise ParameterError(f"trace {source}: no time column (expected one of: t, time)")
    if strap:
        check_strap_roles(found, source)
        return found
    if "omega" not in found and "theta" not in found:
        raise ParameterError(f"trace {source}: no omega or theta column "
                             f"(expected one of: {', '.join(ROLES['omega'] + ROLES['theta'])})")
    return found


def check_strap_roles(present, source: str) -> None:
    """ParameterError unless a strap fit has its force and at least one signal."""
    if "force" not in present:
        raise ParameterError(f"trace {source}: a strap fit needs the user's force on the handle, but "
                             f"there is no F_user column (expected one of: F_user, force_user, "
                             "handle_force, force; in N)")
    if not any(r in present for r in ("tension", "x", "omega", "theta")):
        raise ParameterError(f"trace {source}: a strap fit needs at least one of the columns "
                             "strap_tension, x_handle, omega, theta")


def read_trace(path: str | Path, *, strap: bool = False) -> Trace:
    """Read and check a trace CSV (see the module docstring). Raises ParameterError.

    strap: also read the strap fit's columns (force, tension, x) and require the force
    and one of tension, x, omega, theta (instead of omega or theta)."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            rows = (r for r in csv.reader(f) if r and not r[0].lstrip().startswith("#"))
            header = next(rows, None)
            if header is None:
                raise ParameterError(f"trace {path}: empty file (expected a header row and data rows)")
            found = _locate(header, str(path), strap)
            # streamed into 8-byte arrays: the rows are never all held as text
            cols = {role: array("d") for role in found}
            for k, row in enumerate(rows):
                for role, (i, factor, name) in found.items():
                    cell = row[i].strip() if i < len(row) else ""
                    try:
                        cols[role].append(float(cell) * factor)
                    except ValueError:
                        raise ParameterError(f"trace {path}: column {quoted(name)}, data row {k + 1}: "
                                             f"not a number ({quoted(cell)})") from None
    except FileNotFoundError:
        raise ParameterError(f"trace: file not found: {path}") from None
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise ParameterError(f"trace: cannot read {path}: {err}") from None
    arrays = {role: np.frombuffer(v, dtype=float) if len(v) else np.zeros(0) for role, v in cols.items()}
    return make_trace(arrays["t"], omega=arrays.get("omega"), theta=arrays.get("theta"),
                      tau=arrays.get("tau"), force=arrays.get("force"), tension=arrays.get("tension"),
                      x=arrays.get("x"), source=str(path),
                      columns=tuple((role, found[role][2]) for role in found), strap=strap)


def make_trace(t, *, omega=None, theta=None, tau=None, force=None, tension=None, x=None,
               source: str = "<arrays>", columns: tuple = (), strap: bool = False) -> Trace:
    """A checked `Trace` from arrays (SI): finite values, strictly increasing time.

    Needs omega or theta; with strap=True instead the force and one of tension, x,
    omega, theta (the arrays of a strap fit: F_user in N, tension N, x m)."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ParameterError(f"trace {source}: needs at least 2 samples (got {t.size})")
    named = {"t": t, "omega": omega, "theta": theta, "tau": tau, "force": force, "tension": tension, "x": x}
    out: dict[str, np.ndarray | None] = {}
    for role, values in named.items():
        if values is None:
            out[role] = None
            continue
        values = np.asarray(values, dtype=float)
        if values.shape != t.shape:
            raise ParameterError(f"trace {source}: column {_SHOWN[role] if role in STRAP_ROLES else role} "
                                 f"has {values.size} values, t has {t.size}")
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise ParameterError(f"trace {source}: column {_SHOWN[role] if role in STRAP_ROLES else role} "
                                 f"has {bad.size} NaN/infinite value(s), first at data row {bad[0] + 1}")
        out[role] = values
    if strap:
        check_strap_roles({r for r, v in out.items() if v is not None}, source)
    elif out["omega"] is None and out["theta"] is None:
        raise ParameterError(f"trace {source}: needs an omega or a theta column")
    step = np.diff(t)
    bad = np.flatnonzero(step <= 0)
    if bad.size:
        k = int(bad[0])
        raise ParameterError(f"trace {source}: time must increase strictly, but t = {t[k + 1]:g} s "
                             f"at data row {k + 2} follows t = {t[k]:g} s")
    return Trace(t, out["omega"], out["theta"], out["tau"], source, columns,
                 out["force"], out["tension"], out["x"])


def check_points(trace: Trace, n_params: int, names: tuple = ()) -> None:
    """ParameterError unless the trace has more points than parameters to fit."""
    if trace.n <= n_params:
        listed = f" ({', '.join(names)})" if names else ""
        raise ParameterError(f"trace {trace.source}: {trace.n} points are too few to fit {n_params} "
                             f"parameters{listed}: need at least {n_params + 1}")


def estimate_size(path: str | Path, *, head_bytes: int = 1 << 16) -> dict:
    """{rows, span_s, columns}: about how many data rows `path` holds and the time they
    cover, from its size and its first and last lines, without reading it all (for the
    memory and time a fit will need). Raises ParameterError for a file that is missing,
    unreadable or empty."""
    path = Path(path)
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            head = f.read(head_bytes)
            f.seek(max(0, size - 4096))
            tail = f.read()
    except FileNotFoundError:
        raise ParameterError(f"trace: file not found: {path}") from None
    except OSError as err:
        raise ParameterError(f"trace: cannot read {path}: {err.strerror or err}") from None
    lines = [ln for ln in head.decode("utf-8-sig", "replace").splitlines()
             if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ParameterError(f"trace {path}: empty file (expected a header row and data rows)")
    header = next(csv.reader([lines[0]]))
    body = lines[1:-1] if len(head) == head_bytes else lines[1:]    # the last may be cut
    ends = tail.decode("utf-8", "replace").splitlines()[1:] if size > len(head) else []
    means = [sum(len(ln) + 1 for ln in part) / len(part)         # both ends: t grows longer
             for part in (body, [ln for ln in ends if ln.strip()]) if part]
    per_row = sum(means) / len(means) if means else max(size, 1)
    rows = max(0, round((size - len(lines[0]) - 1) / per_row))
    span = 0.0
    try:
        i = _locate(header, str(path))["t"][0]
        last = [ln for ln in tail.decode("utf-8", "replace").splitlines() if ln.strip()][-1]
        first = next(csv.reader([body[0]])) if body else None
        span = abs(float(next(csv.reader([last]))[i]) - float(first[i])) if first else 0.0
    except (ParameterError, ValueError, IndexError, TypeError, csv.Error):
        pass                                    # read_trace says what is wrong
    return {"rows": int(rows), "span_s": span if math.isfinite(span) else 0.0,
            "columns": tuple(h.strip() for h in header)}
