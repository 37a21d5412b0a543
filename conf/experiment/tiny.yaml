# @package _global_
# A seconds-long smoke run (tests, CI): few terms, few epochs; short records come from
# conf/preset/tiny_<data>.yaml (one per data source that has sizes: the damper, the oscillator),
# so the preset composes with every data source (data=csv: the file's own length).
catalog:
  classical: {selection: {n_terms: 12}, estimator: {n_noise_terms: 2}}
  cluster: {selection: {n_order: 12}, estimator: {n_noise_terms: 2}}
  cluster_bic: {selection: {n_order: 12}, estimator: {n_noise_terms: 2}}
  sem: {selection: {n_max: 4, prerank: 10}}
  rbf: {network: {n_centers: 8}, one_step: {epochs: 8}, free_run: {epochs: 2}, stopping: {patience: 5}, runtime: {log_every: 100}}
  neural_ss:
    linear: {orders: [2]}
    networks: {hidden: 4, na: 4, nb: 4, encoder_hidden: 4}
    training: {horizon: 20, batch_size: 16, batches_per_epoch: 5, epochs: 3, patience: 3}
# one process: a worker's start (imports) costs more than these seconds-long fits save
pipeline_jobs: 1
analysis:
  path_points: 40
  grid_points: 11
