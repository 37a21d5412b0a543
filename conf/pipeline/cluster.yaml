# Section 4.2: term-cluster-based structure selection. Mirrors ClusterPipeline.
defaults:
  - cluster_schema
  - _self_
name: cluster
ylag: 3
xlag: 3
degree: 3
n_order: 30
zero_rtol: 0.1
sign_rtol: 0.05
zero_atol: 0.02
criterion: aic
rule: min
estimator: els
n_noise_terms: 3          # ELS noise terms e(k-1..k-3): all that noise_lag 3, noise_degree 1 allow
refine: simulation       # none | simulation: safeguarded simulation-error refinement (docs/design.md; 10-seed evidence in the README)
lags: unit               # unit: the paper's unit-delayed regressors of the genuine clusters; all: every lag up to ylag/xlag
