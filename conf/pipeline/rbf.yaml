# RBF-NARX neural baseline (torch). Mirrors RBFPipeline.
defaults:
  - rbf_schema
  - _self_
name: rbf
seed: ${seed}
device: cpu
