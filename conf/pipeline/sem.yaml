# Simulation-error selection (Piroddi & Spinelli 2003): ERR pre-ranking, terms added/pruned by free-run error.
# Mirrors workbench.pipelines.sem.SEMPipeline and its parts; every value here equals the constructor's default
# (tests/unit/test_conventions.py).
defaults:
  - sem_schema
  - _self_
name: sem
ylag: 1
xlag: 1
degree: 3
selection:               # SEMSelection
  n_max: 10
  prerank: 30
  criterion: aic
  srr_tol: 0.0
  choice: validation     # validation: the search's model with the best free run on the held-out last 20 %; criterion: AIC alone
  holdout: 0.2
  choice_rtol: 0.05       # the smallest bounded model within 5 % of the best held-out free-run RRSE (0: the best)
  edge_limit: 10.0        # a bounded candidate: k-step growth on the stress record (inputs x 1.5) <= 10x that inside the data (0: off)
  initial: empty          # the search starts from the empty model (Piroddi & Spinelli); output_lags: from y(k-1..k-ylag)
refinement:
  mode: none
