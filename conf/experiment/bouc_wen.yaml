# @package _global_
# The Noël & Schoukens (2016) Bouc–Wen benchmark (docs/design.md): every pipeline with settings for a
# second-order system. Settings were chosen on the `validation` period of the training multisine only,
# never on the test sets (multisine_test, sine_sweep).
defaults:
  - override /data: bouc_wen
  - override /system: noel_schoukens_2016
pipelines: [classical, cluster, rbf]
catalog:
  classical: {ylag: 3, xlag: 3, degree: 3, n_terms: 40}
  cluster: {ylag: 3, xlag: 3, degree: 3, n_order: 40}
  cluster_bic: {ylag: 3, xlag: 3, degree: 3, n_order: 40}
  rbf: {ylag: 4, xlag: 4}
analysis:
  loop_set: sine_sweep
