# @package _global_
# The Noël & Schoukens (2016) Bouc–Wen benchmark (docs/design.md): every pipeline of the default list with
# settings for a second-order system. Settings were chosen on the `validation` period of the training multisine only,
# never on the test sets (multisine_test, sine_sweep).
defaults:
  - override /data: bouc_wen
  - override /system: noel_schoukens_2016
catalog:
  # lags 0..6 of u (direct feedthrough u(k)) and 1..6 of y, degree 3: 560 candidates; AIC picks the size
  classical: {ylag: 6, xlag: {min: 0, max: 6}, degree: 3, selection: {n_terms: 60}}
  # lags: all — the unit-delayed pool cannot hold a second-order model (2 terms, validation RMSE 5.7e-4 m
  # against 1.6e-4 m with every lag of the genuine clusters, on the validation period)
  cluster: {ylag: 6, xlag: 6, degree: 3, selection: {n_order: 40, lags: all}}
  cluster_bic: {ylag: 6, xlag: 6, degree: 3, selection: {n_order: 40}}
  rbf: {ylag: 6, xlag: 6, epochs: 20, free_run_epochs: 5, batch_size: 512}
  # the simulation-error pipeline, where the catalog has it (merged from main); inert otherwise
  sem: {ylag: 6, xlag: {min: 0, max: 6}, degree: 3, selection: {n_max: 30, prerank: 60}}
analysis:
  loop_set: sine_sweep
