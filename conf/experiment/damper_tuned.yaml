# @package _global_
# The damper's classical pipeline with the settings of the search (experiment=tune: Optuna, 24 trials over lags,
# degree, size cap and criterion, each scored by the mean validation free-run RRSE over the four records and seeds
# 0-2; record in docs/results.md, "Settings searches"):
#   python experiments/compare.py experiment=damper_tuned
# Mean RRSE over seeds 0-2: 0.0850 (worst seed 0.126) against 0.1085 (0.191) for the paper's pool that the default
# pipeline keeps (ylag 3, xlag 3, degree 3, <= 40 terms, AIC): better on random and loading-unloading, worse on the
# two sines (seeds 0-4 in docs/results.md). Not the default: the default reproduces the paper's pool.
catalog:
  classical:
    ylag: 4
    xlag: 4
    degree: 3
    selection: {n_terms: 45, criterion: bic}
