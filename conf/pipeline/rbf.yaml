# RBF-NARX neural baseline (torch). Mirrors RBFPipeline (its docstring documents every key; the
# constructor owns the defaults). Examples:
#   catalog.rbf.ylag=2 catalog.rbf.xlag=2         same lag for every input
#   catalog.rbf.xlag=[1,3,1]                      one lag per input, in the data's input order
#   catalog.rbf.time_budget_s=120                 stop training after 120 s, keep the best model (null: none)
#   catalog.rbf.max_batches=null                  epochs of batch_size rows however long the record
defaults:
  - rbf_schema
  - _self_
name: rbf
seed: ${seed}
device: cpu
