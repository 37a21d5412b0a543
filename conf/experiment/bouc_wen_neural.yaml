# @package _global_
# The neural state-space model at full size on the Noël & Schoukens (2016) Bouc–Wen benchmark (docs/design.md,
# "Neural state-space baseline"): 3 states, 16 tanh units in f and h (244 parameters), an encoder from the past
# 15 outputs and inputs, subsections of T = 100 in batches of 128, Adam 1e-3 with clipping, warm-up and cosine
# decay over 40 epochs of 100 steps (~6 min of CPU on one core at ~85 ms a step), the full free run of the last
# identification period (validation_fraction 0.25) scored after each epoch, the best kept. Settings from the
# issue's prototype, never tuned on the test sets (multisine_test, sine_sweep). More epochs (100: ~15 min CPU)
# are the issue's budget; not measured yet.
defaults:
  - override /data: bouc_wen
  - override /system: noel_schoukens_2016
pipelines: [arx, oe, neural_ss]   # the linear baselines beside it (issue 31: in every comparison)
catalog:
  neural_ss:
    linear: {orders: [3]}
    networks: {hidden: 16, na: 15, nb: 15, encoder_hidden: 16}
    training:
      horizon: 100
      batch_size: 128
      batches_per_epoch: 100
      epochs: 40
      lr: 1.0e-3
      lr_final: 1.0e-5
      patience: 40
      validation_fraction: 0.25
      time_budget_s: 3600
pipeline_timeout_s: 3600
analysis:
  loop_set: sine_sweep
