# @package _global_
# Settings search for the damper's classical pipeline (docs/design.md, "Settings search as a Hydra sweep"):
#   python experiments/compare.py -m experiment=tune          (needs the tune extra: pip install -e '.[tune]')
# Optuna (TPE, seeded) proposes lags, degree, size cap and criterion; each trial fits the pipeline alone on the
# seeds of tune.realizations (noise draws) and scores the mean free-run RRSE on the validation records; the
# sweep directory gets tuning.md (every trial) and tuned/experiment/compare_tuned.yaml (the best settings).
# Other pipelines: tune.pipeline=cluster and a search space over catalog.cluster.* (hydra.sweeper.params).
defaults:
  - override /hydra/sweeper: optuna
  - override /tracking: "off"
tune:
  pipeline: classical
  realizations: [0, 1, 2]
  sets: [random, sine_3hz, sine_1hz, loading_unloading]
  base: null
analysis:
  equilibria: false   # a trial scores the free run only; the chosen settings' full run analyses everything
hydra:
  sweeper:
    direction: minimize
    n_trials: 24
    n_jobs: 1
    sampler:
      seed: 0
    # Optuna's range(a, b) includes b (hydra-optuna-sweeper 1.3 maps it to IntUniformDistribution(a, b); the
    # basic sweeper's range(a, b) stops before b): range(1, 4) searches 1..4
    params:
      catalog.classical.ylag: range(1, 4)
      catalog.classical.xlag: range(1, 4)
      catalog.classical.degree: range(2, 4)
      catalog.classical.selection.n_terms: range(10, 45, step=5)
      catalog.classical.selection.criterion: choice(aic, bic)
