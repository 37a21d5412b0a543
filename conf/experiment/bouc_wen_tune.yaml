# @package _global_
# Settings search for the oscillator's classical pipeline (docs/design.md, "Settings search as a Hydra sweep"):
#   python experiments/compare.py -m experiment=bouc_wen_tune   (needs the tune extra: pip install -e '.[tune]')
# Starts from experiment=bouc_wen; each trial fits the classical pipeline alone on the seeds of tune.realizations
# (noise and excitation realizations) and scores the mean free-run RRSE on the held-out training period
# (`validation`); the test records (multisine_test, sine_sweep) are never scored. The best settings are written
# to tuned/experiment/bouc_wen_tuned.yaml in the sweep directory.
defaults:
  - bouc_wen
  - override /hydra/sweeper: optuna
  - override /tracking: "off"
  - _self_
tune:
  pipeline: classical
  realizations: [0, 1, 2]
  sets: [validation]
  base: bouc_wen
analysis:
  equilibria: false
pipeline_jobs: 1
hydra:
  sweeper:
    direction: minimize
    n_trials: 20
    n_jobs: 1
    sampler:
      seed: 0
    # Optuna's range(a, b) includes b (hydra-optuna-sweeper 1.3 maps it to IntUniformDistribution(a, b); the
    # basic sweeper's range(a, b) stops before b): range(2, 7) searches 2..7
    params:
      catalog.classical.ylag: range(2, 7)
      catalog.classical.xlag.max: range(2, 7)
      catalog.classical.selection.n_terms: range(20, 65, step=5)
      catalog.classical.output_functions.degree: range(1, 4)
