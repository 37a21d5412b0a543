"""The peer: SysIdentPy 0.9 FROLS on the same known-structure problem, same session.

SysIdentPy is configured as issue 8 asks: ``FROLS(estimator=LeastSquares(),
info_criteria="aic", ylag=3, xlag=[[1, 2, 3]] * 3, basis_function=Polynomial(degree=3),
n_info_values=40)`` on the known-structure data (N = 1500, inputs x1, x2, x3,
output y). It builds the same 455 candidates and the same 1497 target rows.

Speed, all four timed in the same rounds (peer fit, ours whole, peer ERR pass,
ours FROLS; ratios of the minimum rounds):

- ``speedup_whole_fit`` = SysIdentPy's ``fit`` (candidate matrix, 40
  information-criterion values, final search and LS) / ours doing the same work
  (candidate terms + matrix + dedupe + one FROLS pass with every criterion + LS).
  SysIdentPy re-runs its Householder ERR search once per model size
  (``information_criterion`` calls ``error_reduction_ratio(psi, y, n)`` for
  n = 1..40), so most of this lead is algorithmic;
- ``speedup_single_err_pass`` = one SysIdentPy ``error_reduction_ratio`` pass
  (40 terms) on the deduplicated 1497 x 416 matrix / our FROLS (40 terms, every
  criterion and the LS parameters) on the same matrix: the like-for-like ratio
  (issue 16's target >= 12x; in ``extra_info`` with ``peer_fit_per_our_frols``,
  target >= 300x).

Agreement (checked): both select the same first four terms (the true ones) with
ERR equal to 1e-6 -- in fact to ~3e-16: SysIdentPy adds ``eps`` =
``np.finfo(float).eps`` (2.2e-16) to every ERR value (``_compute_err_slice``),
and normalises by the same sum of y^2 over the rows k >= max_lag as we do.

Explained differences (checked here, and recorded in ``extra_info``):

1. Regressor codes: SysIdentPy's row ``[c1, c2, c3]`` (0 = constant), ``c =
   1000*s + lag`` with s = 1 -> y, 2 -> x1, 3 -> x2, 4 -> x3; column j of its
   matrix equals our Term of those factors up to the rounding of the product
   order (``rtol`` 1e-13). Its column order differs from ours.
2. Duplicate sign^2 columns: SysIdentPy keeps all 455 columns, 39 of them
   identical to others because x3 = sign(.) has x3^2 = 1 (e.g.
   x1(k-1)*x3(k-1)^2 == x1(k-1)); we remove them with ``dedupe`` first. Its ERR
   search has no collinearity guard: once the kept twin is in the model, the
   duplicate's orthogonalised column is round-off (relative norm ~1e-15) and
   its ERR is a ratio of round-off quantities. On this data that ratio
   (~1.2e-6) beats every genuine candidate at step 20: the first 19 terms agree
   exactly, then SysIdentPy selects x1(k-1)*x3(k-1)^2 right after x1(k-1) and
   the two orderings drift apart. Given the deduplicated matrix, SysIdentPy's
   own ERR search reproduces all 40 of our terms (asserted).
3. Model size: SysIdentPy uses the *first rise* of AIC with e_var = var(residual,
   ddof=1); ours takes the global minimum of N*log(RSS/N) + 2n. The spurious
   duplicate at step 20 adds a parameter without lowering the RSS, so
   SysIdentPy's AIC rises there and it stops at 19 terms; on the deduplicated
   matrix its criterion (and ours, either rule) picks 38.
"""

from __future__ import annotations

import numpy as np
import pytest
from benchtools import Ref

# -- workbench names used here (public API; update here when modules move) -----------------
from workbench.narx import (
    Factor,
    Term,
    candidate_terms,
    dedupe,
    frols,
    regressor_matrix,
)
from workbench.systems.examples import KNOWN_TERMS

sysidentpy = pytest.importorskip("sysidentpy", reason="peer benchmark needs the `bench` extra (sysidentpy)")
from sysidentpy.basis_function import Polynomial
from sysidentpy.model_structure_selection import FROLS
from sysidentpy.parameter_estimation import LeastSquares
from sysidentpy.utils.information_matrix import build_lagged_matrix

INPUTS = ("x1", "x2", "x3")
SIGNAL_OF_CODE = {1: "y", 2: "x1", 3: "x2", 4: "x3"}  # SysIdentPy: 1 = output, 2.. = inputs in X order
N_TRIED = 40
ERR_TOL = 1e-6
PEER_ROUNDS = 3  # one SysIdentPy fit takes seconds
SHORT_REPEAT = 3  # the three short computations run this many times per round
MIN_SPEEDUP = 10.0  # generous floor; the targets are in extra_info and the gate compares with the baseline


def code_to_term(row) -> Term:
    """SysIdentPy regressor code row (e.g. [4001, 3001, 1001]) -> our Term (y(k-1)*x2(k-1)*x3(k-1))."""
    return Term(tuple(Factor(SIGNAL_OF_CODE[int(c) // 1000], int(c) % 1000) for c in row if int(c) != 0))


def make_peer() -> FROLS:
    return FROLS(
        order_selection=True,
        n_info_values=N_TRIED,
        info_criteria="aic",
        estimator=LeastSquares(),
        ylag=3,
        xlag=[[1, 2, 3]] * 3,
        basis_function=Polynomial(degree=3),
    )


@pytest.fixture(scope="module")
def peer_data(known_problem):
    ds = known_problem["dataset"]
    X = np.column_stack([ds.inputs[name] for name in INPUTS])
    return X, ds.output.reshape(-1, 1)


def ours_full(signals, target):
    """Our equivalent of SysIdentPy's fit: pool (terms, matrix, dedupe), FROLS + criteria + LS."""
    terms = candidate_terms("y", list(INPUTS), ylag=3, xlag=3, degree=3)
    P = regressor_matrix(terms, signals)
    kept = list(dedupe(terms, P).kept)
    return frols(
        np.asfortranarray(P[:, kept]),
        target,
        [terms[i] for i in kept],
        n_terms=N_TRIED,
        criterion="aic",
        check_duplicates=False,
    )


@pytest.mark.filterwarnings("ignore:Psi matrix might have linearly dependent rows")
def test_bench_sysidentpy_frols(benchmark, interleaved, known_problem, peer_data) -> None:
    X, Y = peer_data
    signals, target = known_problem["signals"], known_problem["y"]
    P, terms = known_problem["P"], known_problem["terms"]
    ours_kept = set(known_problem["kept"])
    P416, terms416 = known_problem["P_kept"], known_problem["terms_kept"]

    # SysIdentPy's own candidate matrix and the columns our dedupe keeps, in its column order
    peer_model = make_peer()
    lagged = build_lagged_matrix(X, Y, peer_model.xlag, peer_model.ylag, "NARMAX")
    psi = peer_model.basis_function.fit(lagged, peer_model.max_lag, peer_model.ylag, peer_model.xlag, "NARMAX")
    peer_terms = [code_to_term(r) for r in peer_model.regressor_space(len(INPUTS))]
    col = {t: j for j, t in enumerate(terms)}
    kept_peer = [j for j, t in enumerate(peer_terms) if col[t] in ours_kept]
    psi416 = np.asfortranarray(psi[:, kept_peer])

    model = interleaved.run(
        lambda: make_peer().fit(X=X, y=Y),
        {
            "ours_full": Ref(
                "ours: candidate terms + matrix + dedupe + FROLS + criteria (N = 1500)",
                lambda: ours_full(signals, target),
                SHORT_REPEAT,
            ),
            "peer_err": Ref(
                f"SysIdentPy error_reduction_ratio, {N_TRIED} terms, {psi416.shape[0]}x{psi416.shape[1]}",
                lambda: make_peer().error_reduction_ratio(psi416, Y, N_TRIED),
                SHORT_REPEAT,
            ),
            "ours_frols": Ref(
                f"ours: frols, {N_TRIED} terms + criteria + LS, {P416.shape[0]}x{P416.shape[1]}",
                lambda: frols(P416, target, terms416, n_terms=N_TRIED, criterion="aic", check_duplicates=False),
                SHORT_REPEAT,
            ),
        },
        rounds=PEER_ROUNDS,
        warmup_rounds=0,
    )
    peer_s = interleaved.target.best_cpu  # CPU seconds, minimum rounds (see benchtools.py)
    ref = interleaved.refs
    speedup = peer_s / ref["ours_full"].best_cpu
    single = ref["peer_err"].best_cpu / ref["ours_frols"].best_cpu
    per_frols = peer_s / ref["ours_frols"].best_cpu
    ours = ours_full(signals, target)

    # -- agreement on the known-structure system ---------------------------------
    assert [code_to_term(r) for r in model.regressor_code] == peer_terms
    chosen = [peer_terms[int(i)] for i in model.pivv]
    n_chosen = len(chosen)
    ours_terms = [str(t) for t in ours.terms]
    peer_first = [str(t) for t in chosen]
    agree = next((k for k in range(min(n_chosen, N_TRIED)) if peer_first[k] != ours_terms[k]), min(n_chosen, N_TRIED))
    err_diff = np.abs(np.asarray(model.err[:4]) - ours.err[:4])
    known = {str(Term.parse(t)) for t in KNOWN_TERMS}

    # column mapping: every SysIdentPy column is our Term's column (up to product-order rounding)
    assert psi.shape == P.shape and set(peer_terms) == set(col)
    np.testing.assert_allclose(psi, P[:, [col[t] for t in peer_terms]], rtol=1e-13, atol=0)

    # SysIdentPy's own ERR search on the deduplicated matrix reproduces all 40 of our terms
    # (the same twin of each duplicate pair as our dedupe keeps)
    err2, piv2, _ = make_peer().error_reduction_ratio(psi416, Y, N_TRIED)
    peer_dedup = [str(peer_terms[kept_peer[int(p)]]) for p in piv2[:N_TRIED]]
    dedup_err_diff = float(np.max(np.abs(np.asarray(err2[:N_TRIED]) - ours.err[:N_TRIED])))
    # the full 455-column search over 40 terms: where (and why) the orderings split
    _err40, piv40, _ = make_peer().error_reduction_ratio(psi, Y, N_TRIED)
    peer40 = [str(peer_terms[int(p)]) for p in piv40[:N_TRIED]]
    split = next((k for k in range(N_TRIED) if peer40[k] != ours_terms[k]), N_TRIED)
    split_term = peer40[split] if split < N_TRIED else None
    split_is_duplicate = split_term is not None and any(
        str(a) == split_term for a, _ in dedupe(known_problem["terms"], P).removed
    )

    interleaved.report(
        {},
        peer_rounds=PEER_ROUNDS,
        short_repeat=SHORT_REPEAT,
        speedup_whole_fit=speedup,
        speedup_single_err_pass=single,
        peer_fit_per_our_frols=per_frols,
        target_single_err_pass=12.0,
        target_peer_fit_per_our_frols=300.0,
        meets_target=bool(single >= 12.0 and per_frols >= 300.0),
        sysidentpy_version=sysidentpy.__version__,
        first4_ours=ours_terms[:4],
        first4_sysidentpy=peer_first[:4],
        err_first4_max_abs_diff=float(err_diff.max()),
        terms_agreeing_in_order_chosen=agree,
        terms_agreeing_in_order_40=split,
        sysidentpy_term_where_orders_split=split_term,
        split_term_is_duplicate_column=split_is_duplicate,
        sysidentpy_chosen_size=n_chosen,
        ours_chosen_size_aic_min=ours.chosen_size,
        dedup_sysidentpy_same_40_terms=peer_dedup == ours_terms,
        dedup_err_max_abs_diff=dedup_err_diff,
    )
    assert peer_first[:4] == ours_terms[:4], benchmark.extra_info
    assert set(ours_terms[:4]) == known
    assert float(err_diff.max()) < ERR_TOL, benchmark.extra_info
    assert peer_dedup == ours_terms, benchmark.extra_info
    assert split == N_TRIED or split_is_duplicate, benchmark.extra_info  # the only cause of a split here
    assert dedup_err_diff < ERR_TOL
    assert speedup > MIN_SPEEDUP, benchmark.extra_info
