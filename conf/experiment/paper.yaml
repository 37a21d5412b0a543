# @package _global_
# The paper's comparison: default damper data, classical vs cluster-based vs RBF.
pipelines: [arx, oe, classical, cluster, rbf]   # with the linear baselines
seed: 0
