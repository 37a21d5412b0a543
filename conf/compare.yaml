# Main experiment: the classical, cluster-based, simulation-error (sem) and RBF pipelines side by side
# on the same Bouc–Wen MR damper data (Martins & Aguirre 2016), beside the linear baselines arx and oe
# (every free-run error is also given as a ratio to the better of the two).
# `pipelines` lists the entries of `catalog` to run, in order: any subset, or two
# variants of one (e.g. pipelines=[cluster,cluster_bic]).
defaults:
  - compare_schema
  - data: mr_damper
  - system: leva_piroddi_2002
  - pipeline@catalog.classical: classical
  - pipeline@catalog.cluster: cluster
  - pipeline@catalog.cluster_bic: cluster_bic
  - pipeline@catalog.sem: sem
  - pipeline@catalog.rbf: rbf
  - pipeline@catalog.arx: arx
  - pipeline@catalog.oe: oe
  - pipeline@catalog.neural_ss: neural_ss   # at a small size here (~10 s on the damper); full size: experiment=bouc_wen_neural
  - tracking: rerun
  - _self_
  - optional experiment: null   # after _self_: a preset overrides this file's values
  - optional preset@data: ${experiment}_${data}   # a preset's sizes for this data source (conf/preset/)

seed: 0
pipelines: [arx, oe, classical, cluster, sem, rbf, neural_ss]   # arx, oe: the linear baselines every error is compared with
blas_threads: 1          # small LS problems run fastest single-threaded (and NumPy/SciPy BLAS pools don't fight)
pipeline_jobs: auto      # processes fitting the pipelines side by side, this one included (1: one after another here); auto: the usable cores, at most one per pipeline, in a single run, 1 in a multirun job
pipeline_timeout_s: 900  # a fit or analysis running longer is recorded as failed ("timeout")
data_cache: outputs/.cache/data  # simulated data (the oscillator's) cached by its recipe's hash, verified on use; "" off
overwrite: false         # true: replace an earlier run's outputs in output_dir / hydra.run.dir (else refused)

hydra:
  job:
    name: compare   # the entry point lives in workbench.app.main
    chdir: false
  run:     # ${unique:}: this process's own suffix, so two runs started in the same second never share a directory
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}-${unique:}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}-${unique:}
    subdir: ${hydra.job.num}
  callbacks:
    run_dir:   # claims hydra.run.dir before Hydra writes into it; a re-run's .hydra record is kept aside
      _target_: workbench.app.callbacks.RunDirectoryCallback
    sweep:
      _target_: workbench.app.callbacks.SweepCallback
      aggregate: true
      recording: true
