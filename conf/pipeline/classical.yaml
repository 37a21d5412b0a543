# Section 4.1: ERR + AIC over the 455-term pool, ELS. Mirrors ClassicalPipeline and its parts
# (workbench.pipelines.parts); every value here equals the constructor's default (tests/unit/test_conventions.py),
# the schema supplies the rest and each part's _target_. Examples:
#   catalog.classical.selection.criterion=bic    catalog.classical.estimator.method=ls
#   catalog.classical.refinement.mode=simulation catalog.classical.refinement.stress=0  (safeguard off)
defaults:
  - classical_schema
  - _self_
name: classical
ylag: 3
xlag: 3
degree: 3
selection:               # FROLSSelection: ERR ordering of up to n_terms terms, sized by the criterion
  n_terms: 40
  criterion: aic
  rule: min
  choice: validation     # validation: size by free-run error on the held-out last 20 % (criterion reported beside); criterion: AIC alone
  holdout: 0.2
  choice_rtol: 0.05       # the smallest bounded model within 5 % of the best held-out free-run RRSE (0: the best)
  edge_limit: 0.0         # no edge test (cluster, sem: 10): the damper's classical models meet the k-step criterion without it (0 of 20
                          # set-runs fail) and lose accuracy with it (seeds 0-4, worst loading-unloading RRSE 0.57 -> 1.07; docs/results.md)
estimator:               # Estimator: extended least squares
  method: els
  n_noise_terms: 3       # ELS noise terms e(k-1..k-3): all that noise_lag 3, noise_degree 1 allow
refinement:              # Refinement: none | simulation (simulation-error refinement of the final parameters)
  mode: none
