# @package _global_
# The neural state-space model at full size on the Noël & Schoukens (2016) Bouc–Wen benchmark (docs/design.md,
# "Neural state-space baseline"): 3 states, 16 tanh units in f and h (244 parameters), an encoder from the past
# 15 outputs and inputs, subsections of T = 100 in batches of 128, Adam 3e-3 with clipping, warm-up and cosine
# decay over 500 epochs of 100 steps, trained on the mean of the first three identification periods
# (average_period: noise std 8e-6 / √3 m; subsections wrap around the period), the full free run of the fourth
# (validation_fraction 0.25, as recorded) scored after each epoch, the best kept. A step costs ~14 ms of one
# core (the compiled rollout), so the schedule takes ~12 min of CPU; cpu_budget_s (15 min) only guards it.
# Settings from the issue's prototype; lr 3e-3 (not 1e-3) chosen on the validation period (2-min runs: 1.75e-5 vs
# 2.13e-5 m), 500 epochs (not 250) on it too (validation RMSE seeds 0/1: 1.03e-5/8.9e-6 -> 9.0e-6/8.6e-6 m); never
# on the test sets. Measured (issue 33; seeds 0/1/2, one core shared with other jobs; training CPU
# 698/724/615 s): validation RMSE 9.0e-6/8.6e-6/8.9e-6 m (its noise std 8e-6 included), multisine_test
# 4.95e-6/5.16e-6/5.06e-6 m (median 5.06e-6, 1 % above the issue's 5.0e-6; before: 1.30/1.33/1.22e-5 after
# 63-93 epochs of the old recipe), sine_sweep 1.15e-5/5.7e-6/9.4e-6 m. 250 epochs (~6 min CPU): multisine_test
# 7.4e-6/6.7e-6/7.4e-6 m.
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
      epochs: 500
      lr: 3.0e-3
      lr_final: 1.0e-5
      patience: 500
      validation_fraction: 0.25
      time_budget_s: 3600
      cpu_budget_s: 900
      average_period: ${data.multisine.samples_per_period}
pipeline_timeout_s: 3600
analysis:
  loop_set: sine_sweep
