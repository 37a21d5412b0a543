"""The analyses of Martins & Aguirre (2016), section 3 and 4.3, as pure functions.

- Examples 3.1 and 3.2: equilibria, loops for several ω, their confinement by H;
- Propositions 3.1 and 3.2: closed forms against the polynomial root solver on
  random stable models;
- the identified model (19): bounding structure, stability domain, operating
  range on data records, local-memory signature and the loop family obtained
  by varying one parameter (Fig. 9(b)).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from workbench.analysis.hysteresis import (
    BoundingStructure,
    RIHResult,
    bounding_structure,
    containment,
    last_cycle,
    local_memory,
    loop_area,
    operating_range,
    parameter_family,
    rih_check,
    stability_interval,
)
from workbench.analysis.uncertainty import StabilityBounds, stability_bounds
from workbench.core.metrics import rrse
from workbench.data import Dataset
from workbench.narx.estimation import fit_narx
from workbench.narx.model import PolynomialNARX
from workbench.narx.terms import Term
from workbench.systems.examples import example_3_1, example_3_2, sine_drive

#: The paper's identified model, eq. (19) (normalised data; x1 = E, x2 = v, x3 = sign(v)).
MODEL_19_TERMS = ("y(k-1)", "x3(k-1)", "x1(k-1)*x2(k-1)", "y(k-1)*x2(k-1)*x3(k-1)")
MODEL_19_THETA = (0.8536, 0.0388, 0.6143, -0.4407)


def model_19_reestimated(ds: Dataset, estimator: str = "ls") -> tuple[PolynomialNARX, StabilityBounds]:
    """Model (19)'s structure re-estimated on the record ``ds`` (inputs E, v, sign(v), normalised) with its
    parameter covariance, and the ends of its stability domain in x̄2·x̄3 with their delta-method standard
    errors (docs/design.md, "Model validation: uncertainty")."""
    if ds.input_matrix.shape[1] != 3:
        raise ValueError(f"model (19) needs the inputs (E, v, sign(v)); {ds.name!r} has {list(ds.input_names)}")
    sig = {"y": ds.output, **{f"x{i + 1}": ds.input_matrix[:, i] for i in range(3)}}
    m, _ = fit_narx([Term.parse(t) for t in MODEL_19_TERMS], sig, "y", ["x1", "x2", "x3"], estimator=estimator)
    return m, stability_bounds(m, ["x2", "x3"])


def model_19(terms: Sequence[str] = MODEL_19_TERMS, theta: Sequence[float] = MODEL_19_THETA) -> PolynomialNARX:
    """The paper's identified model (19) of Martins & Aguirre (2016), sec. 4.3: a polynomial NARX of y on the
    inputs x1, x2, x3 with the given ``terms`` and parameters ``theta`` (defaults: the published values).
    """
    return PolynomialNARX("y", ["x1", "x2", "x3"], terms, theta)


@dataclass(frozen=True)
class LoopRun:
    """A free run of an example model on x = sin(ωk): inputs (N, 2), output (N,)."""

    omega: float
    u: np.ndarray
    y: np.ndarray
    area: float
    inside: float  # fraction of samples inside the bounding structure


@dataclass(frozen=True)
class ExampleResult:
    """One of the paper's examples 3.1/3.2 (Martins & Aguirre 2016, sec. 3) checked: its bounding structure
    H against the closed form per branch on ``x_grid`` (``max_error``: the largest deviation), and the free runs
    ``loops`` on x = sin(ωk) with the rate-independence check ``rih``.
    """

    name: str
    model: PolynomialNARX
    structure: BoundingStructure
    x_grid: np.ndarray
    expected: dict[str, np.ndarray]  # the paper's closed form per branch, on x_grid
    max_error: float  # max |numeric - closed form| over both branches
    loops: tuple[LoopRun, ...]
    rih: RIHResult


@dataclass(frozen=True)
class PropositionCheck:
    """Closed forms of Prop. 3.1/3.2 vs the root solver on random stable models."""

    n_models: int
    max_rel_error_31: float
    max_rel_error_32: float
    stability_agrees: bool


@dataclass(frozen=True)
class Model19Result:
    """Model (19)'s analyses (Martins & Aguirre 2016, sec. 4.3): its stability interval of m = x2·x3, the
    bounding structure on ``v_grid`` at e = ``e_fixed``, the operating range and local-memory RMSEs per data
    record, the free-run RRSE per record, and the loop family of Fig. 9(b) (``family``: free runs (n_values, N)
    on ``family_set`` for each value of θ[``family_term``], with their loop areas).
    """

    model: PolynomialNARX
    stability_interval: tuple[float, float]
    structure: BoundingStructure
    v_grid: np.ndarray
    e_fixed: float
    operating_range: dict[str, float] = field(default_factory=dict)
    local_memory: dict[str, dict[str, float]] = field(default_factory=dict)
    rrse: dict[str, float] = field(default_factory=dict)
    family_term: str = ""
    family_values: tuple[float, ...] = ()
    family: np.ndarray | None = None  # (n_values, N) free runs on ``family_set``
    family_set: str = ""
    family_areas: tuple[float, ...] = ()


def _example(
    name: str,
    model: PolynomialNARX,
    closed: Mapping[str, callable],
    omegas: Sequence[float],
    rih_omegas: Sequence[float],
    periods: float,
    y0: float,
) -> ExampleResult:
    xs = np.linspace(-1.0, 1.0, 81)
    H = bounding_structure(model, {"x": xs}, phi="phi")
    expected = {b: np.asarray(f(xs), dtype=float) for b, f in closed.items()}
    err = max(float(np.nanmax(np.abs(H.branches[b].unique_stable - expected[b]))) for b in expected)
    loops = []
    for w in omegas:
        U = sine_drive(w, n_periods=periods)
        y = model.simulate(U, [y0]).y
        lo = np.minimum(closed["loading"](U[:, 0]), closed["unloading"](U[:, 0]))
        hi = np.maximum(closed["loading"](U[:, 0]), closed["unloading"](U[:, 0]))
        n = len(y) // 3  # skip the approach from the initial condition
        cyc = last_cycle(U[:, 0])
        loops.append(LoopRun(float(w), U, y, loop_area(U[cyc, 0], y[cyc]), containment(y[n:], lo[n:], hi[n:], 1e-9)))
    rih = rih_check(model, rih_omegas, lambda w: sine_drive(w, n_periods=2), phi="phi", x="x", y0=[y0])
    return ExampleResult(name, model, H, xs, expected, err, tuple(loops), rih)


def example_results(
    omegas: Sequence[float] = (1.0, 0.1), rih_omegas: Sequence[float] = (0.5, 0.1, 0.02, 0.004), periods: float = 4.0
) -> tuple[ExampleResult, ExampleResult]:
    """Examples 3.1 (ȳ = ±5) and 3.2 (ȳ = 12.5 + 2.5x̄³ / 2.5 + 2.5x̄³)."""
    e31 = _example(
        "example_3_1",
        example_3_1(),
        {
            "loading": lambda x: np.full_like(np.asarray(x, float), 5.0),
            "unloading": lambda x: np.full_like(np.asarray(x, float), -5.0),
        },
        omegas,
        rih_omegas,
        periods,
        0.0,
    )
    e32 = _example(
        "example_3_2",
        example_3_2(),
        {
            "loading": lambda x: 12.5 + 2.5 * np.asarray(x, float) ** 3,
            "unloading": lambda x: 2.5 + 2.5 * np.asarray(x, float) ** 3,
        },
        omegas,
        rih_omegas,
        periods,
        7.5,
    )
    return e31, e32


def check_propositions(n_models: int = 50, seed: int | np.random.Generator = 0) -> PropositionCheck:
    """Random stable models of Prop. 3.1 (AR in y and φ) and 3.2 (+ constant, y·φ cross term)."""
    rng = np.random.default_rng(seed)
    e31 = e32 = 0.0
    agree = True
    for _ in range(n_models):
        ny, nphi = int(rng.integers(1, 4)), int(rng.integers(1, 4))
        cy = rng.uniform(-0.9, 0.9, ny) / ny
        cp = rng.normal(size=nphi)
        terms = [f"y(k-{i})" for i in range(1, ny + 1)] + [f"phi(k-{j})" for j in range(1, nphi + 1)]
        m = PolynomialNARX("y", ["phi"], terms, np.concatenate([cy, cp]))
        for p in (1.0, -1.0):
            (eq,) = m.equilibria([p])
            expect = p * cp.sum() / (1 - cy.sum())
            e31 = max(e31, abs(eq.y - expect) / max(1.0, abs(expect)))
        sy, syp, s0, sphi = rng.uniform(-0.6, 0.6), rng.uniform(-0.35, 0.35), rng.normal(), rng.normal()
        m2 = PolynomialNARX("y", ["phi"], ["y(k-1)", "y(k-1)*phi(k-1)", "1", "phi(k-1)"], [sy, syp, s0, sphi])
        for p in (1.0, -1.0):
            (eq,) = m2.equilibria([p])
            expect = (p * sphi + s0) / (1 - sy - p * syp)
            e32 = max(e32, abs(eq.y - expect) / max(1.0, abs(expect)))
            agree &= eq.stable == (abs(sy + p * syp) < 1)
    return PropositionCheck(n_models, e31, e32, bool(agree))


def analyse_model_19(
    records: Mapping[str, Dataset],
    model: PolynomialNARX | None = None,
    *,
    e_fixed: float | None = None,
    grid_points: int = 61,
    window: int = 25,
    family_term: str = "y(k-1)*x2(k-1)*x3(k-1)",
    family_values: Sequence[float] = (-0.6, -0.4407, -0.3, -0.15),
    family_set: str = "sine_1hz",
) -> Model19Result:
    """Model (19)'s bounding structure, stability domain and behaviour on data ``records``.

    ``records``: normalised datasets with inputs (E, v, sign(v)) and aux ``x``.
    """
    m = model or model_19()
    lo, hi = stability_interval(m, ["x2", "x3"])
    any_ds = next(iter(records.values()))
    e = float(np.mean(any_ds.input_matrix[:, 0])) if e_fixed is None else float(e_fixed)
    v = np.linspace(-1.0, 1.0, grid_points)
    H = bounding_structure(m, {"x1": e, "x2": v}, phi="x3")
    out = Model19Result(
        m, (lo, hi), H, v, e, family_term=family_term, family_values=tuple(family_values), family_set=family_set
    )
    for name, ds in records.items():
        U = ds.input_matrix
        out.operating_range[name] = float(np.mean(operating_range(m, U)))
        sim = m.simulate(U, ds.output[:1])
        out.rrse[name] = rrse(ds.output, sim.y, 1)
        if "x" in ds.aux and not sim.diverged:
            lm = local_memory(ds.output, sim.y, ds.aux["x"], window, 1)
            out.local_memory[name] = {
                "rmse_near_reversal": lm.rmse_near,
                "rmse_elsewhere": lm.rmse_far,
                "ratio": lm.ratio,
            }
    if family_set in records:
        ds = records[family_set]
        fam = parameter_family(m, family_term, family_values, ds.input_matrix, ds.output[:1])
        x = ds.aux.get("x", ds.input_matrix[:, 1])
        cyc = last_cycle(x)
        areas = tuple(loop_area(x[cyc], f[cyc]) for f in fam)
        out = Model19Result(**{**out.__dict__, "family": fam, "family_areas": areas})
    return out
