"""Property-based tests (hypothesis) of the NARX core: terms, equilibria, FROLS, simulation.

Each test draws a bounded number of examples (``deadline=None``: timings of the
first call include compilation) so the folder stays fast.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from workbench.narx import Factor, PolynomialNARX, Term, candidate_terms, frols
from workbench.narx.regressors import regressor_matrix

FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

names = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,5}", fullmatch=True)
factors = st.builds(Factor, names, st.integers(0, 12), st.integers(1, 5))
terms = st.lists(factors, max_size=5).map(lambda fs: Term(tuple(fs)))


# -- terms -----------------------------------------------------------------------------


@FAST
@given(terms)
def test_term_string_round_trips(t):
    s = str(t)
    back = Term.parse(s)
    assert back == t and str(back) == s and hash(back) == hash(t)
    assert Term.parse(s.replace("*", " * ")) == t  # spaces are ignored
    assert back.cluster == t.cluster and back.max_lag == t.max_lag and back.degree == t.degree


@FAST
@given(st.lists(factors, min_size=1, max_size=5), st.randoms(use_true_random=False))
def test_term_is_canonical_whatever_the_factor_order(fs, rnd):
    shuffled = list(fs)
    rnd.shuffle(shuffled)
    assert Term(tuple(fs)) == Term(tuple(shuffled))
    assert str(Term(tuple(fs))) == str(Term.parse("*".join(str(f) for f in shuffled)))


# -- equilibria ------------------------------------------------------------------------


def _stable_coefficients(draw, n, radius):
    """n coefficients with sum |c| = radius * u, u in [0, 1): the companion matrix is stable."""
    raw = np.array(draw(st.lists(st.floats(-1, 1), min_size=n, max_size=n)))
    total = np.abs(raw).sum()
    scale = draw(st.floats(0.0, radius))
    return raw * (scale / total) if total > 1e-12 else raw * 0.0


def _one_step(model: PolynomialNARX, y_bar: float, u_bar) -> float:
    """F(ȳ, ū) by the regressor route (independent of the static polynomial)."""
    L = model.max_lag
    U = np.tile(np.asarray(u_bar, dtype=float), (L + 1, 1))
    return float(model.predict_one_step(U, np.full(L + 1, y_bar))[L])


@st.composite
def prop31_models(draw):
    ny, nphi = draw(st.integers(1, 3)), draw(st.integers(1, 3))
    cy = _stable_coefficients(draw, ny, 0.95)
    cphi = np.array(draw(st.lists(st.floats(-3, 3), min_size=nphi, max_size=nphi)))
    terms = [f"y(k-{i + 1})" for i in range(ny)] + [f"x(k-{j + 1})" for j in range(nphi)]
    return PolynomialNARX("y", ["x"], terms, np.concatenate([cy, cphi])), cy.sum(), cphi.sum()


@FAST
@given(prop31_models())
def test_prop31_linear_equilibria(case):
    """y_k = Σ c_y^i y_{k-i} + Σ c_φ^j φ_{k-j}: ȳ = ±Σ_φ / (1 - Σ_y), stable."""
    model, sy, sphi = case
    for phi in (1.0, -1.0):
        eqs = model.equilibria([phi])
        if sphi == 0.0 and sy == 0.0:
            assert len(eqs) == 1 and eqs[0].y == 0.0
        assert len(eqs) == 1
        e = eqs[0]
        assert e.y == pytest.approx(phi * sphi / (1.0 - sy), rel=1e-9, abs=1e-12)
        assert abs(_one_step(model, e.y, [phi]) - e.y) <= 1e-9 * max(1.0, abs(e.y))
        assert e.stable and e.spectral_radius < 1.0


@st.composite
def prop32_models(draw):
    a = draw(st.floats(-0.95, 0.95))
    room = 0.95 - abs(a)
    c = draw(st.floats(-room, room))
    b, d = draw(st.floats(-3, 3)), draw(st.floats(-3, 3))
    m = PolynomialNARX("y", ["x"], ["y(k-1)", "x(k-1)", "y(k-1)*x(k-1)", "1"], [a, b, c, d])
    return m, a, b, c, d


@FAST
@given(prop32_models())
def test_prop32_equilibria_and_stability(case):
    """Adds Σ_0 and y·φ: ȳ = (±Σ_φ + Σ_0) / (1 - Σ_y ∓ Σ_yφ); Jacobian Σ_y ± Σ_yφ."""
    model, a, b, c, d = case
    for phi in (1.0, -1.0):
        (e,) = model.equilibria([phi])
        assert e.y == pytest.approx((phi * b + d) / (1.0 - a - phi * c), rel=1e-9, abs=1e-12)
        assert abs(_one_step(model, e.y, [phi]) - e.y) <= 1e-9 * max(1.0, abs(e.y))
        assert e.eigenvalues[0].real == pytest.approx(a + phi * c, abs=1e-12)
        assert e.stable


POOL = candidate_terms("y", ["x"], 2, 2, 3)


@st.composite
def polynomial_models(draw):
    lin = _stable_coefficients(draw, 2, 0.9)
    extra = draw(
        st.lists(
            st.sampled_from([t for t in POOL if str(t) not in ("y(k-1)", "y(k-2)")]),
            min_size=1,
            max_size=5,
            unique=True,
        )
    )
    theta = draw(st.lists(st.floats(-0.5, 0.5), min_size=len(extra), max_size=len(extra)))
    return PolynomialNARX(
        "y", ["x"], [Term.parse("y(k-1)"), Term.parse("y(k-2)"), *extra], np.concatenate([lin, theta])
    )


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(polynomial_models(), st.floats(-1, 1))
def test_equilibria_are_fixed_points_and_stability_is_right(model, u):
    """Prop. 3.3 models: every returned ȳ satisfies ȳ = F(ȳ, ū) to 1e-9 (relative to the
    size of the terms); an equilibrium flagged stable with margin attracts a nearby start."""
    try:
        eqs = model.equilibria([u])
    except ValueError as exc:  # F(ȳ) ≡ ȳ: documented degenerate case
        assert "degenerate" in str(exc)
        return
    ys = [e.y for e in eqs]
    assert ys == sorted(ys) and len(set(ys)) == len(ys)
    for e in eqs:
        assert math.isfinite(e.y)
        P = regressor_matrix(model.terms, {"y": np.full(3, e.y), "x": np.full(3, u)}, start=2)
        size = float(np.abs(P[0]) @ np.abs(model.theta))
        assert abs(_one_step(model, e.y, [u]) - e.y) <= 1e-9 * max(1.0, size, abs(e.y))
        assert e.stable == bool(np.all(np.abs(e.eigenvalues) < 1.0))
        if e.spectral_radius < 0.8 and abs(e.y) < 1e3:
            y0 = e.y + 1e-7 * max(1.0, abs(e.y))
            sim = model.simulate(np.full((600, 1), u), [y0, y0])
            assert not sim.diverged
            assert abs(sim.y[-1] - e.y) <= 1e-8 * max(1.0, abs(e.y))


# -- FROLS -----------------------------------------------------------------------------


@st.composite
def frols_problems(draw):
    N = draw(st.integers(5, 60))
    M = draw(st.integers(1, 12))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    cols = []
    for _ in range(M):
        kind = draw(st.sampled_from(["gauss", "sign", "dup", "scaled", "zero", "const", "tiny"]))
        if kind == "gauss" or not cols and kind in ("dup", "scaled"):
            cols.append(rng.standard_normal(N))
        elif kind == "sign":
            cols.append(rng.integers(-1, 2, N).astype(float))
        elif kind == "dup":
            cols.append(cols[rng.integers(len(cols))].copy())
        elif kind == "scaled":
            cols.append(cols[rng.integers(len(cols))] * draw(st.floats(-1e3, 1e3)))
        elif kind == "zero":
            cols.append(np.zeros(N))
        elif kind == "const":
            cols.append(np.ones(N))
        else:
            cols.append(1e-150 * rng.standard_normal(N))
    P = np.column_stack(cols)
    how = draw(st.sampled_from(["noise", "combo", "exact"]))
    w = rng.standard_normal(M)
    y = {"noise": rng.standard_normal(N), "combo": P @ w + 0.1 * rng.standard_normal(N), "exact": P @ w}[how]
    return (
        P,
        y,
        draw(st.sampled_from(["aic", "aicc", "bic", "fpe", "lilc"])),
        draw(st.sampled_from(["min", "first_rise"])),
    )


@pytest.mark.filterwarnings("ignore:invalid value encountered in subtract:RuntimeWarning")  # AICc = inf rows
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(frols_problems())
def test_frols_invariants_on_random_data(problem):
    P, y, crit, rule = problem
    try:
        sel = frols(P, y, n_terms=P.shape[1], criterion=crit, rule=rule, check_duplicates=False)
    except ValueError as exc:  # only the documented refusals
        assert ("identically zero" in str(exc) and not np.any(y)) or "all candidate columns are zero" in str(exc)
        return
    n = len(sel.indices)
    assert len(set(sel.indices)) == n and len(set(sel.terms)) == n, "a term selected twice"
    assert np.all(sel.err >= 0.0) and np.all(sel.err <= 1.0 + 1e-12), sel.err
    assert sel.cumulative_err[-1] <= 1.0 + 1e-9
    assert np.all(np.isfinite(sel.theta)) and np.all(np.isfinite(sel.sigma2)) and np.all(sel.sigma2 >= 0)
    assert 1 <= sel.chosen_size <= n
    # ERR and residual variance come from one pass and must agree: 1 - ΣERR = RSS / yᵀy
    yy = float(y @ y)
    np.testing.assert_allclose(1.0 - sel.cumulative_err, sel.sigma2 * len(y) / yy, atol=1e-8)
    # never a zero column, never two copies of one direction
    chosen = P[:, list(sel.indices)]
    peak = np.max(np.abs(chosen), axis=0)
    assert np.all(peak > 0), "a zero column selected"
    chosen = chosen / peak  # (columns may be ~1e-300: normalise before squaring)
    unit = chosen / np.linalg.norm(chosen, axis=0)
    gram = np.abs(unit.T @ unit) - np.eye(n)
    assert np.all(gram < 1.0 - 1e-9), "collinear candidates both selected"


# -- simulation never raises on divergence ----------------------------------------------


@st.composite
def wild_models(draw):
    pool = candidate_terms("y", ["x"], 2, 1, 3)
    chosen = draw(st.lists(st.sampled_from(pool), min_size=1, max_size=6, unique=True))
    if draw(st.booleans()):
        chosen.append(Term.parse(f"y(k-1)^{draw(st.integers(4, 300))}"))
        chosen = list(dict.fromkeys(chosen))
    theta = draw(st.lists(st.floats(-5, 5, allow_subnormal=False), min_size=len(chosen), max_size=len(chosen)))
    return PolynomialNARX("y", ["x"], chosen, theta)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(wild_models(), st.integers(0, 2**32 - 1), st.sampled_from([None, 1e3, 1e300, math.inf]), st.floats(-3, 3))
def test_simulate_flags_divergence_instead_of_raising(model, seed, bound, y0):
    N = 60
    U = np.random.default_rng(seed).uniform(-2, 2, (N, 1))
    L = model.max_lag
    sim = model.simulate(U, [y0] * L, bound=bound)  # must not raise
    assert sim.y.shape == (N,)
    at = sim.diverged_at
    if not sim.diverged:
        assert at is None and np.all(np.isfinite(sim.y)) and np.all(np.abs(sim.y) <= sim.bound)
        at = N
    else:
        assert L <= at < N and np.all(np.isnan(sim.y[at:])) and "diverged" in sim.message
    head = sim.y[:at]
    assert np.all(np.isfinite(head)) and np.all(np.abs(head) <= sim.bound)
    # the free run before the divergence is the model's recursion, sample by sample ...
    if at > L:
        with np.errstate(all="ignore"):
            one = model.predict_one_step(U[:at], head)
            P = regressor_matrix(model.terms, {"y": head, "x": U[:at, 0]}, start=L)
            size = np.abs(P) @ np.abs(model.theta)
        ok = np.isfinite(size) & (size < 1e290)  # the reference itself overflows beyond
        err = np.abs(one[L:][ok] - head[L:][ok])
        assert np.all(err <= 1e-9 * np.maximum(size[ok], 1.0)), "free run != one-step recursion"

    # ... and at the divergence sample the recursion really leaves the bound (or overflows)
    if sim.diverged:
        nxt = np.append(head, 0.0)
        with np.errstate(all="ignore"):
            v = model.predict_one_step(U[: at + 1], nxt)[at] if at >= L else np.nan
        assert not np.isfinite(v) or abs(v) >= sim.bound * (1 - 1e-9), (at, v, sim.bound)


def test_an_equilibrium_at_the_smallest_subnormal_is_found():
    """The case hypothesis found (a fresh clone's CI run): y(k) = 5e-324, every other coefficient 0. The balancing
    scale makes every coefficient subnormal; the negligible-coefficient test is relative, so ȳ = 5e-324 is found
    (it was reported as "degenerate static model: every ȳ is an equilibrium")."""
    m = PolynomialNARX("y", ["x"], ["y(k-1)", "x(k-1)", "y(k-1)*x(k-1)", "1"], [0.0, 0.0, 0.0, 5e-324])
    for phi in (1.0, -1.0, 0.0):
        (e,) = m.equilibria([phi])
        assert e.y == 5e-324 and e.stable
