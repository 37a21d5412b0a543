# @package _global_
# The paper's comparison: default damper data, classical vs cluster-based vs RBF.
pipelines: [classical, cluster, rbf]
seed: 0
