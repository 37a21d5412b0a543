# Section 4.1: ERR + AIC over the 455-term pool, ELS. Mirrors ClassicalPipeline.
defaults:
  - classical_schema
  - _self_
name: classical
ylag: 3
xlag: 3
degree: 3
n_terms: 40
criterion: aic
rule: min
estimator: els
n_noise_terms: 3          # ELS noise terms e(k-1..k-3): all that noise_lag 3, noise_degree 1 allow
refine: none             # none | simulation (simulation-error refinement of the final parameters)
