# @package _global_
# The oscillator with the benchmark's measured training record (workbench/data/records/README.md) in place of the
# simulated one: python experiments/compare.py experiment=bouc_wen_real
# Periods 2-4 of the record identify, period 5 validates (the first is the transient from rest); the test records
# (multisine_test, sine_sweep) are simulated by the built-in oscillator from `seed`. Settings: experiment=bouc_wen's,
# unchanged (chosen on simulated realizations' validation periods, never on this record's test results).
defaults:
  - bouc_wen
  - _self_
data:
  training_record: benchmark
  multisine: {n_periods: 4}
  aux: []
