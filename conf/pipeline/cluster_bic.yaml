# The cluster pipeline sized by BIC instead of AIC (run it beside `cluster`).
defaults:
  - cluster
  - _self_
name: cluster_bic
selection:
  criterion: bic
