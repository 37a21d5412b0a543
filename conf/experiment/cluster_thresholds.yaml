# @package _global_
# How the cluster pipeline's "tends to zero" threshold shapes the model (5 seeds x 5 thresholds):
#   python experiments/compare.py -m experiment=cluster_thresholds
pipelines: [arx, oe, cluster]   # the linear baselines beside it (fractions of a second)
hydra:
  sweeper:
    params:
      seed: range(5)
      catalog.cluster.selection.zero_atol: 0.0,0.005,0.01,0.02,0.05
