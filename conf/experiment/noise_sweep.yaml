# @package _global_
# Noise sweep: python experiments/compare.py -m experiment=noise_sweep
pipelines: [arx, oe, classical, cluster, sem, rbf]
hydra:
  sweeper:
    params:
      seed: 0,1,2
      data.output_noise: 0.0,0.05,0.1
