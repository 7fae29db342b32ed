"""Is the law right? The residual against the data's noise floor, a runs test, and the
six loss laws compared by AIC and BIC, with a verdict in words.

- Noise floor (`noise_floor`): the timing noise of the impulses estimated from the data
  alone, without any law: the third difference of the times of one magnet's impulses
  over consecutive revolutions (t_{n+3N} − 3t_{n+2N} + 3t_{n+N} − t_n, inside a segment)
  is, for white timing noise of σ, of variance 20σ²; the smooth motion contributes
  (2π)³·d³t/dθ³, negligible next to a sensor's jitter. σ = 1.4826·MAD/√20.
- Runs test (Wald-Wolfowitz) on the residual's sign, run counts summed over the
  segments: z = (R − E R)/√Var R; z < −3 (too few sign changes) marks a structured
  residual, which a wrong law leaves.
- AIC = n ln(RSS/n) + 2P, BIC = n ln(RSS/n) + P ln n, P counting every fitted parameter
  (the nuisance ones too). `auto` picks the law of lowest BIC.
- A structured residual makes the intervals too narrow (its errors are correlated): they
  are widened by √((1 + ρ)/(1 − ρ)), ρ the residual's lag-1 autocorrelation inside the
  segments (the variance of a mean of an AR(1) series; ρ capped at 0.99), and flagged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .impulses import Impulses
from .laws import SYMBOL, TERMS, LawFit, law_estimates, law_terms

#: runs-test z below which the residual counts as structured
RUNS_Z = -3.0
#: ρ is capped here for the widening (×14 at most): past it the residual is the law's
#: error, not noise, and the per-segment scatter is the better guide
RHO_CAP = 0.99
#: a law "does not describe" the wheel when the best law's BIC is lower by more than this
BIC_MARGIN = 10.0


def noise_floor(imp: Impulses, segments) -> float:
    """Timing noise of the impulses, s (module docstring); nan with too few revolutions."""
    N, d3 = imp.per_rev, []
    for s in segments:
        c, t = imp.count[s.start:s.stop], imp.t[s.start:s.stop]
        pos = {int(k): float(v) for k, v in zip(c, t)}
        for k in c:
            try:
                a, b, e, f = (pos[int(k) + j * N] for j in range(4))
            except KeyError:
                continue
            d3.append(f - 3 * e + 3 * b - a)
    if len(d3) < 10:
        return math.nan
    d = np.asarray(d3)
    return float(1.4826 * np.median(np.abs(d - np.median(d))) / math.sqrt(20.0))


def runs_test(residual: np.ndarray, segment: np.ndarray) -> tuple[float, int, float]:
    """(z, runs, expected runs) of the residual's sign, counted within each segment."""
    R = E = V = 0.0
    for k in np.unique(segment):
        s = np.sign(residual[segment == k])
        s = s[s != 0]
        n1, n2 = float(np.sum(s > 0)), float(np.sum(s < 0))
        n = n1 + n2
        if n1 == 0 or n2 == 0:
            R += 1 if n else 0
            E += 1 if n else 0
            continue
        R += 1 + np.sum(s[1:] != s[:-1])
        E += 1 + 2 * n1 * n2 / n
        V += 2 * n1 * n2 * (2 * n1 * n2 - n) / (n * n * (n - 1))
    z = (R - E) / math.sqrt(V) if V > 0 else 0.0
    return float(z), int(R), float(E)


def lag1(residual: np.ndarray, segment: np.ndarray) -> float:
    """Lag-1 autocorrelation of the residual inside the segments."""
    same = segment[1:] == segment[:-1]
    a, b = residual[1:][same], residual[:-1][same]
    den = math.sqrt(float(np.sum(a * a)) * float(np.sum(b * b)))
    return float(np.sum(a * b) / den) if den > 0 else 0.0


@dataclass(eq=False)
class LawScore:
    fit: LawFit
    aic: float
    bic: float
    runs_z: float
    rho: float
    floor_ratio: float          #: residual RMS / noise floor

    @property
    def structured(self) -> bool:
        return self.runs_z < RUNS_Z

    def as_dict(self) -> dict:
        f = self.fit
        return {"law": f.law, "residual_rms_s": f.rms, "aic": self.aic, "bic": self.bic, "runs_z": self.runs_z,
                "lag1_autocorrelation": self.rho, "residual_over_noise_floor": self.floor_ratio,
                "structured": self.structured, "n_params": f.n_params,
                "values": f.values, "drag_factor": f.values.get("drag", 0.0) * 1e6}


def score(fit: LawFit, floor: float) -> LawScore:
    n = fit.residual.size
    ll = n * math.log(max(fit.rss, 1e-300) / n)
    z, _, _ = runs_test(fit.residual, fit.segment)
    return LawScore(fit, ll + 2 * fit.n_params, ll + fit.n_params * math.log(n), z,
                    lag1(fit.residual, fit.segment), fit.rms / floor if floor > 0 else math.inf)


@dataclass(eq=False)
class Comparison:
    """The laws fitted to the same segments, the one chosen, and what to say about it."""

    scores: dict                #: law → LawScore
    chosen: str
    best: str                   #: lowest BIC
    floor: float                #: noise floor, s
    requested: str              #: a law or "auto"
    verdict: str = ""
    auto_reason: str = ""
    widen: float = 1.0
    estimates: dict = field(default_factory=dict)   #: the chosen law's, widened and with causes

    @property
    def fit(self) -> LawFit:
        return self.scores[self.chosen].fit

    def as_dict(self) -> dict:
        return {"requested": self.requested, "chosen": self.chosen, "best_by_bic": self.best,
                "noise_floor_s": self.floor, "verdict": self.verdict, "auto_reason": self.auto_reason,
                "interval_widening": self.widen, "laws": {k: v.as_dict() for k, v in self.scores.items()}}


def _terms_text(terms) -> str:
    words = {"linear": "a linear term (b)", "quadratic": "a quadratic term (k)",
             "coulomb": "Coulomb friction (τ_c)"}
    parts = [words[t] for t in terms]
    return parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " and " + parts[-1]


def compare(fits: dict, floor: float, requested: str, max_rel_halfwidth: float = 0.5) -> Comparison:
    """Score each law, pick one (requested or, for auto, the lowest BIC), say why."""
    scores = {law: score(f, floor) for law, f in fits.items()}
    order = sorted(scores, key=lambda k: scores[k].bic)
    best = order[0]
    chosen = best if requested == "auto" else requested
    comp = Comparison(scores, chosen, best, floor, requested)
    sb, sc = scores[best], scores[chosen]
    if requested == "auto" and len(order) > 1:
        nxt = order[1]
        d = scores[nxt].bic - sb.bic
        extra = [t for t in law_terms(nxt) if t not in law_terms(best)]
        why = (f"its extra {_terms_text(extra)} does not lower the residual enough to pay for it"
               if extra and set(law_terms(best)) <= set(law_terms(nxt)) else
               f"its residual is {scores[nxt].fit.rms / sb.fit.rms:.3g}× larger")
        comp.auto_reason = (f"auto picks {best}: the lowest BIC of the {len(order)} laws; the next, {nxt}, "
                            f"is {d:.1f} higher ({why})")
    ratio = sc.fit.rms / sb.fit.rms
    floor_txt = (f"{sc.floor_ratio:.3g}× the noise floor {floor:.2g} s" if math.isfinite(sc.floor_ratio)
                 else "no noise floor measurable")
    if chosen != best and sc.bic - sb.bic > BIC_MARGIN and ratio > 1.0 + 1e-9:
        missing = [t for t in law_terms(best) if t not in law_terms(chosen)]
        what = _terms_text(missing) if missing else f"the {best} law"
        verb = "lowers" if len(missing) <= 1 else "lower"
        comp.verdict = (f"the {chosen} law does not describe this wheel: {what} {verb} the residual {ratio:.3g}× "
                        f"(BIC {sc.bic - sb.bic:.0f} higher than {best}'s; residual {sc.fit.rms:.3g} s, {floor_txt}, runs "
                        f"test z = {sc.runs_z:.1f})")
    elif chosen != best:
        comp.verdict = (f"the {chosen} law describes this wheel about as well as {best} (BIC {sc.bic - sb.bic:+.1f}, "
                        f"residual {sc.fit.rms:.3g} s, {floor_txt})")
    elif sc.structured:
        comp.verdict = (f"no law of the {len(order)} describes this wheel to its noise: the best, {best}, leaves "
                        f"a structured residual ({sc.fit.rms:.3g} s, {floor_txt}, runs test z = {sc.runs_z:.1f})")
    else:
        comp.verdict = (f"the {chosen} law describes this wheel: residual {sc.fit.rms:.3g} s, {floor_txt}, "
                        f"runs test z = {sc.runs_z:.1f}")
    if sc.structured:
        rho = min(max(sc.rho, 0.0), RHO_CAP)
        comp.widen = math.sqrt((1 + rho) / (1 - rho))
        comp.verdict += f"; the residual is structured: intervals widened ×{comp.widen:.3g} and flagged"
    f = sc.fit
    lin = f.lin
    x = np.array([f.values[n] for n in f.names])
    comp.estimates = law_estimates(lin, f.names, x, np.maximum(np.abs(x), 1e-12), f.confidence,
                                   max_rel_halfwidth, widen=comp.widen)
    if chosen != best and sc.bic - sb.bic > BIC_MARGIN:        # refusals get their real cause
        other = sb.fit.estimates
        for n, e in comp.estimates.items():
            if e.identifiable:
                continue
            alt = other.get(n)
            alt_txt = (f"; under the {best} law {SYMBOL[n]} = {alt.value:.4g} ± {alt.high - alt.value:.2g} {alt.unit}"
                       if alt is not None and alt.identifiable else "")
            comp.estimates[n] = type(e)(n, e.unit, None, None, None, None, False,
                                        f"{e.reason}; but the cause is the {chosen} law, which does not describe "
                                        f"this wheel (residual {ratio:.3g}× that of {best}){alt_txt}")
    return comp


__all__ = ["Comparison", "LawScore", "TERMS", "compare", "lag1", "noise_floor", "runs_test", "score"]
