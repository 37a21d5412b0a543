# RBF-NARX neural baseline (torch). Mirrors RBFPipeline and its parts (workbench.rbf.parts; their docstrings
# document every key); every value here equals the constructor's default (tests/unit/test_conventions.py), the
# schema supplies the rest and each part's _target_. Examples:
#   catalog.rbf.ylag=2 catalog.rbf.xlag=2         same lag for every input
#   catalog.rbf.xlag=[1,3,1]                      one lag per input, in the data's input order
#   catalog.rbf.network.n_centers=60              60 Gaussian units
#   catalog.rbf.free_run.epochs=0                 no free-run fine-tuning
#   catalog.rbf.stopping.time_budget_s=120        stop training after 120 s, keep the best model (null: none)
#   catalog.rbf.one_step.max_batches=null         epochs of batch_size rows however long the record
defaults:
  - rbf_schema
  - _self_
name: rbf
seed: ${seed}
network:                 # Network: Gaussian units, k-means centres, ridge output layer
  n_centers: 40
one_step:                # OneStep: teacher-forced one-step MSE (phase 1)
  epochs: 600
  lr: 0.003
free_run:                # FreeRun: free-run MSE, truncated BPTT (phase 2; epochs 0: none)
  epochs: 200
  lr: 0.001
stopping:                # Stopping: held-out tail, patience, time budget
  validation_fraction: 0.2
  patience: 80
  time_budget_s: 600.0
runtime:                 # Runtime: device (cpu | cuda | auto), torch threads, progress lines
  device: cpu
