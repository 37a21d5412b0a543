# Section 4.2: term-cluster-based structure selection. Mirrors ClusterPipeline and its parts
# (workbench.pipelines.parts); every value here equals the constructor's default (tests/unit/test_conventions.py),
# the schema supplies the rest and each part's _target_.
defaults:
  - cluster_schema
  - _self_
name: cluster
ylag: 3
xlag: 3
degree: 3
selection:               # ClusterSelection: the term-cluster rule
  n_order: 30
  zero_rtol: 0.1
  sign_rtol: 0.05
  zero_atol: 0.02
  criterion: aic
  rule: min
  lags: unit             # unit: the paper's unit-delayed regressors of the genuine clusters; all: every lag up to ylag/xlag
  choice: validation     # validation: size by free-run error on the held-out last 20 % (criterion reported beside); criterion: AIC alone
  holdout: 0.2
  choice_rtol: 0.05       # the smallest bounded model within 5 % of the best held-out free-run RRSE (0: the best)
  edge_limit: 10.0        # a bounded candidate: k-step growth on the stress record (inputs x 1.5) <= 10x that inside the data (0: off)
estimator:               # Estimator: extended least squares
  method: els
  n_noise_terms: 3       # ELS noise terms e(k-1..k-3): all that noise_lag 3, noise_degree 1 allow
refinement:              # Refinement: safeguarded simulation-error refinement (docs/design.md; 10-seed evidence in docs/results.md)
  mode: simulation
  max_nfev: 100
  ridge: 0.0
  stress: 1.5            # a refined model must stay bounded with the continuous identification inputs x 1.5 (0: no safeguard)
  shooting: 100          # multi-step objective: plus free runs of 100-sample segments from measured outputs (0: free run alone)
  edge_limit: 10.0       # and its k-step growth on the stress record <= max(10, the start's) x that inside the data (0: off)
