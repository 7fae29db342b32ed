"""Fitting a wheel's losses from its impulse stream alone: the segments where it runs
free, every loss law fitted jointly over them, the law chosen, its diagnostics and the
per-segment scatter (`fit_impulses`). See `laws` (the model), `segments` (where the
wheel runs free) and `diagnostics` (the verdict)."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..params import ParameterError
from .diagnostics import Comparison, compare, noise_floor
from .impulses import Impulses
from .laws import LAWS, law_params
from .segments import find_segments


@dataclass(eq=False)
class ImpulseFit:
    impulses: Impulses
    segments: list
    comparison: Comparison
    inertia: float
    scatter: dict = field(default_factory=dict)

    @property
    def fit(self):
        return self.comparison.fit

    @property
    def estimates(self) -> dict:
        return self.comparison.estimates

    def device_values(self) -> dict:
        """damping, drag, friction of the chosen law: refused ones and the terms it leaves out at 0."""
        out = self.fit.device_values()
        for n, e in self.estimates.items():
            if not e.identifiable:
                out[n] = 0.0
        return out

    def as_dict(self) -> dict:
        est = {n: {"value": e.value, "low": e.low, "high": e.high, "stderr": e.stderr, "unit": e.unit,
                   "identifiable": e.identifiable, "reason": e.reason} for n, e in self.estimates.items()}
        drag = self.estimates.get("drag")
        return {"impulses": self.impulses.summary(), "inertia_kg_m2": self.inertia,
                "segments": [s.as_dict() for s in self.segments], "estimates": est,
                "drag_factor": None if drag is None or not drag.identifiable else
                {"value": drag.value * 1e6, "low": drag.low * 1e6, "high": drag.high * 1e6},
                "magnet_offsets_rad": [float(v) for v in self.fit.magnet_offsets],
                "comparison": self.comparison.as_dict(), "per_segment": self.scatter,
                "residual_unit": "s (impulse timing)",
                "interval_method": "linearised covariance s^2 (J^T J)^-1, nuisance parameters projected out, "
                                   "Student t; widened when the residual is structured"}


def fit_impulses(imp: Impulses, *, inertia: float, law: str = "auto", confidence: float = 0.95,
                 trim_rev: float = 1.0, scatter: bool = True) -> ImpulseFit:
    """Find the free-running segments, fit all six laws over them (I = `inertia`, kg m²),
    pick `law` (or, for "auto", the lowest BIC) and score it."""
    if law != "auto":
        law_params(law)                      # ParameterError for an unknown name
    if not 0 < confidence < 1:
        raise ParameterError(f"confidence must be in (0, 1) (got {confidence!r})")
    from .laws import fit_law, segment_scatter
    segments = find_segments(imp, trim_rev=trim_rev)
    if not segments:
        raise ParameterError(f"impulses {imp.source}: no unpowered segment found (no stretch of at least 3 "
                             "revolutions where the wheel slows down by itself)")
    fits = {name: fit_law(imp, segments, name, inertia=inertia, confidence=confidence) for name in LAWS}
    comp = compare(fits, noise_floor(imp, segments), law)
    out = ImpulseFit(imp, segments, comp, inertia)
    if scatter and len(segments) > 1:
        out.scatter = segment_scatter(imp, segments, comp.fit)
    return out
