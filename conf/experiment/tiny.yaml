# @package _global_
# A seconds-long smoke run (tests, CI): short records, few terms, few epochs.
data:
  n_samples: 900
  n_identification: 500
  sine_3hz_duration: 1.0
  sine_1hz_duration: 2.0
  loading_unloading_period: 2.0
  loading_unloading_cycles: 2.0
catalog:
  classical: {n_terms: 12, n_noise_terms: 2}
  cluster: {n_order: 12, n_noise_terms: 2}
  cluster_bic: {n_order: 12, n_noise_terms: 2}
  sem: {n_max: 4, prerank: 10}
  rbf: {epochs: 8, free_run_epochs: 2, n_centers: 8, patience: 5, log_every: 100}
analysis:
  path_points: 40
  grid_points: 11
