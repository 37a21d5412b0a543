# @package _global_
# Five noise and excitation realizations of the oscillator comparison (docs/results.md reports median and worst):
#   python experiments/compare.py -m experiment=bouc_wen_seeds tracking=off
# with experiment=bouc_wen_real beside it as one more realization (the measured training record).
defaults:
  - bouc_wen
  - _self_
pipeline_jobs: 1
hydra:
  sweeper:
    params:
      seed: range(5)
