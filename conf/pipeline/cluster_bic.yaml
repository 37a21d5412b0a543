# The cluster pipeline sized by BIC alone, the one-step criterion, instead of the held-out free-run choice
# (run it beside `cluster`).
defaults:
  - cluster
  - _self_
name: cluster_bic
selection:
  criterion: bic
  choice: criterion
