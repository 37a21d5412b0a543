"""Correlation-based model validity tests (Billings & Voon 1986; Billings 2013, ch. 5; docs/design.md,
"Model validation: residual correlation tests").

With ξ(k) the one-step residuals and u an input, every series mean-removed and each correlation
normalised by the product of the standard deviations,

    φ_ab(τ) = Σ_k ã(k − τ) b̃(k) / √(Σ ã² Σ b̃²)        (a leads b by τ),

an adequate model has, at the 95 % level (band ±1.96/√N),

- φ_ξξ(τ) = δ(τ)                       lags 1..L      (residuals white; symmetric, τ = 0 is 1)
- φ_uξ(τ) = 0                          lags −L..L     (no linear input effect left)
- φ_ξ(ξu)(τ) = 0, (ξu)(k) = ξ(k−1)u(k−1)   lags 0..L  (no input–residual product left)
- φ_(u²)'ξ(τ) = 0, (u²)' = u² − mean   lags −L..L     (no even input effect left in ξ)
- φ_(u²)'ξ²(τ) = 0                     lags −L..L     (none in ξ²)

for every input (the two (u²)' tests only where u² is not constant: not for a multi-valued input such as
sign(v), whose square is 1). All five are computed on −L..L for the plots; the verdict reads the lags
listed.

Verdict rule (one function = a family of M lag tests, each at 95 %): the function **passes** unless the
family would be rejected at the 1 % level under white residuals independent of the input, by either of

- too many exceedances: more than q lags outside ±1.96/√N, q the smallest count with
  P(Binomial(M, 0.05) > q) ≤ 0.5 % (M = 41 lags: q = 6, 15 %; M = 20: q = 4);
- one large exceedance: a lag outside ±z/√N with z the Bonferroni bound Φ⁻¹(1 − 0.005/(2M)) (M = 41: 3.84; M = 20: 3.66).

The first catches broad misfit (coloured residuals), the second a single strong lag (a missing term at one
delay). Each function has a false-rejection probability ≤ 1 % (asymptotically, for white residuals), so an
adequate one-input model passes all five in about 95 % of records (union bound; estimated parameters and
correlated lags move it a little: 47 of 50 seeds in the tests).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from workbench.core.lazy import lazy

special = lazy("scipy.special")  # not scipy.stats: its import takes ~1.4 s, on every run's critical path

#: function key -> its label as the field writes it
FUNCTIONS = {
    "xi_xi": "φ_ξξ",
    "u_xi": "φ_uξ",
    "xi_xiu": "φ_ξ(ξu)",
    "u2_xi": "φ_(u²)'ξ",
    "u2_xi2": "φ_(u²)'ξ²",
}
#: two-sided per-lag level of the band and the family-wise levels of the verdict (module docstring)
LAG_LEVEL = 0.05
COUNT_LEVEL = 0.005
PEAK_LEVEL = 0.005
DEFAULT_MAX_LAG = 20


def correlation(a: np.ndarray, b: np.ndarray, max_lag: int) -> np.ndarray:
    """φ_ab(τ) (2L+1,) for τ = −L..L: Σ_k ã(k−τ) b̃(k) / √(Σã² Σb̃²), ã, b̃ mean-removed (N,) each.
    NaN where a or b is constant."""
    a = np.asarray(a, dtype=float) - np.mean(a)
    b = np.asarray(b, dtype=float) - np.mean(b)
    den = float(np.sqrt((a @ a) * (b @ b)))
    N = a.shape[0]
    out = np.full(2 * max_lag + 1, np.nan)
    if not den > 0.0:
        return out
    for i, tau in enumerate(range(-max_lag, max_lag + 1)):
        out[i] = (a[: N - tau] @ b[tau:] if tau >= 0 else a[-tau:] @ b[: N + tau]) / den
    return out


@lru_cache(maxsize=64)
def verdict_limits(m: int) -> tuple[int, float]:
    """(q, z): the most lags allowed outside the 95 % band, and the Bonferroni peak bound (× 1/√N), for a
    family of ``m`` lags (module docstring)."""
    q = 0
    while special.bdtrc(q, m, LAG_LEVEL) > COUNT_LEVEL:  # the smallest q with P(X > q) <= level, X ~ B(m, p)
        q += 1
    z = -float(special.ndtri(PEAK_LEVEL / (2 * m)))  # the normal's upper PEAK_LEVEL / 2m quantile
    return q, z


@dataclass(frozen=True)
class CorrelationTest:
    """One function φ over lags −L..L: ``values`` (2L+1,), the verdict over ``verdict_lags``.

    ``band`` = 1.96/√N; ``outside``: lags of the verdict outside it; ``limit``: the most allowed (q);
    ``peak_bound``: the Bonferroni bound z/√N; ``passed`` (None where the test does not apply: ``reason``).
    """

    function: str
    input: str | None
    lags: np.ndarray
    values: np.ndarray
    verdict_lags: np.ndarray
    band: float
    outside: int
    limit: int
    peak: float
    peak_bound: float
    passed: bool | None
    reason: str = ""

    @property
    def label(self) -> str:
        """The function's label with its input, e.g. ``"φ_uξ [v]"``."""
        return FUNCTIONS[self.function] + (f" [{self.input}]" if self.input else "")

    @property
    def share_outside(self) -> float | None:
        """The share of the verdict lags outside the band (None where the test does not apply)."""
        return None if self.passed is None else self.outside / len(self.verdict_lags)

    def to_dict(self) -> dict:
        """The verdict as JSON-ready values (the summary's): function, label, input, passed, the lags outside, tested
        and allowed, the peak and its bound, the band (not the per-lag values).
        """
        return {
            "function": self.function,
            "label": FUNCTIONS[self.function],
            "input": self.input,
            "passed": self.passed,
            "share_outside": self.share_outside,
            "lags_outside": self.outside,
            "lags_tested": int(len(self.verdict_lags)),
            "max_allowed_outside": self.limit,
            "peak": self.peak,
            "peak_bound": self.peak_bound,
            "band": self.band,
            **({"not_applicable": self.reason} if self.reason else {}),
        }


def _verdict_lags(function: str, L: int) -> np.ndarray:
    if function == "xi_xi":
        return np.arange(1, L + 1)
    if function == "xi_xiu":
        return np.arange(0, L + 1)
    return np.arange(-L, L + 1)


def _test(function: str, name: str | None, lead: np.ndarray, follow: np.ndarray, L: int) -> CorrelationTest:
    N = follow.shape[0]
    lags = np.arange(-L, L + 1)
    phi = correlation(lead, follow, L)
    vl = _verdict_lags(function, L)
    band = 1.959963984540054 / np.sqrt(N)
    q, z = verdict_limits(len(vl))
    if not np.all(np.isfinite(phi)):
        why = f"{name or 'the residual'} is constant: no correlation to test"
        return CorrelationTest(function, name, lags, phi, vl, band, 0, q, float("nan"), z / np.sqrt(N), None, why)
    sel = np.abs(phi[vl + L])
    outside, peak = int(np.sum(sel > band)), float(np.max(sel))
    passed = outside <= q and peak <= z / np.sqrt(N)
    return CorrelationTest(function, name, lags, phi, vl, band, outside, q, peak, z / np.sqrt(N), bool(passed))


def _not_applicable(function: str, name: str, L: int, N: int, why: str) -> CorrelationTest:
    vl = _verdict_lags(function, L)
    q, z = verdict_limits(len(vl))
    nan = np.full(2 * L + 1, np.nan)
    band = 1.959963984540054 / np.sqrt(N)
    return CorrelationTest(
        function, name, np.arange(-L, L + 1), nan, vl, band, 0, q, float("nan"), z / np.sqrt(N), None, why
    )


def correlation_tests(
    residuals: np.ndarray,
    inputs: Mapping[str, np.ndarray],
    max_lag: int = DEFAULT_MAX_LAG,
    multi_valued: Iterable[str] = (),
) -> list[CorrelationTest]:
    """The five functions of the module docstring for residuals ξ (N,) and each input (N,) (aligned with
    ξ: the same samples), φ_ξξ once, the others per input; the (u²)' tests are not applicable for the
    ``multi_valued`` inputs and where u² is constant."""
    xi = np.asarray(residuals, dtype=float).reshape(-1)
    N = xi.shape[0]
    if isinstance(max_lag, bool) or not isinstance(max_lag, (int, np.integer)) or not 1 <= max_lag < N // 2:
        raise ValueError(f"max_lag must be an integer in 1..{N // 2 - 1} for {N} residuals, got {max_lag!r}")
    if not np.all(np.isfinite(xi)):
        raise ValueError(f"residuals have a non-finite value at {int(np.flatnonzero(~np.isfinite(xi))[0])}")
    multi = set(multi_valued)
    out = [_test("xi_xi", None, xi, xi, max_lag)]
    for name, u in inputs.items():
        u = np.asarray(u, dtype=float).reshape(-1)
        if u.shape != xi.shape:
            raise ValueError(f"input {name!r} has {u.shape[0]} samples, the residuals {N}")
        out.append(_test("u_xi", name, u, xi, max_lag))
        xiu = np.r_[0.0, xi[:-1] * u[:-1]]  # (ξu)(k) = ξ(k-1) u(k-1)
        out.append(_test("xi_xiu", name, xiu, xi, max_lag))
        u2 = u**2 - np.mean(u**2)
        if name in multi or not np.any(np.abs(u2) > 1e-12 * max(1.0, float(np.max(u**2)))):
            why = f"{name} is multi-valued (u² carries no information)" if name in multi else f"{name}² is constant"
            out += [_not_applicable(f, name, max_lag, N, why) for f in ("u2_xi", "u2_xi2")]
            continue
        out.append(_test("u2_xi", name, u2, xi, max_lag))
        out.append(_test("u2_xi2", name, u2, xi**2, max_lag))
    return out


@dataclass(frozen=True)
class ResidualAnalysis:
    """The correlation tests of one predictor's residuals (``predictor``: e.g. "NARMAX", "NARX part") on
    the record ``record`` (N residuals)."""

    predictor: str
    record: str
    n_residuals: int
    tests: tuple[CorrelationTest, ...]

    @property
    def passed(self) -> bool | None:
        """All applicable functions pass (None if none applies)."""
        v = [t.passed for t in self.tests if t.passed is not None]
        return all(v) if v else None

    def by_function(self) -> dict[str, bool | None]:
        """Per function: passes for every input where it applies (None: applies nowhere)."""
        out: dict[str, bool | None] = {}
        for f in FUNCTIONS:
            v = [t.passed for t in self.tests if t.function == f and t.passed is not None]
            out[f] = all(v) if v else None
        return out

    def to_dict(self) -> dict:
        """The analysis as JSON-ready values: predictor, record, residual count, verdicts (overall and
        per function) and every test's :meth:`CorrelationTest.to_dict`.
        """
        return {
            "predictor": self.predictor,
            "record": self.record,
            "n_residuals": self.n_residuals,
            "passed": self.passed,
            "functions": self.by_function(),
            "tests": [t.to_dict() for t in self.tests],
        }


def residual_analysis(
    predictor: str,
    record: str,
    residuals: np.ndarray,
    inputs: Mapping[str, np.ndarray],
    max_lag: int = DEFAULT_MAX_LAG,
    multi_valued: Iterable[str] = (),
) -> ResidualAnalysis:
    """:func:`correlation_tests` wrapped with what they were computed on."""
    tests = correlation_tests(residuals, inputs, max_lag, multi_valued)
    return ResidualAnalysis(predictor, record, int(np.asarray(residuals).shape[0]), tuple(tests))
