# @package _global_
# The neural state-space model at full size on the Noël & Schoukens (2016) Bouc–Wen benchmark (docs/design.md,
# "Neural state-space baseline"): 3 states, 16 tanh units in f and h (244 parameters), an encoder from the past
# 15 outputs and inputs, subsections of T = 100 in batches of 128, Adam 3e-3 with clipping, warm-up and cosine
# decay over 600 epochs of 100 steps, trained on the mean of the first three identification periods
# (average_period: noise std 8e-6 / √3 m; subsections wrap around the period), the full free run of the fourth
# (validation_fraction 0.25, as recorded) scored after each epoch, the best kept. A step costs ~12 ms of one
# core on a quiet machine (the compiled rollout; up to ~16 ms while the other core is busy), so the schedule takes
# 12-15 min of CPU; cpu_budget_s (15 min) stops it at the epoch that passes 900 s (one of the three runs below).
# Settings from the issue's prototype; lr 3e-3 (not 1e-3) chosen on the validation period (2-min runs: 1.75e-5 vs
# 2.13e-5 m); epochs on it too: 250 -> 500 (validation RMSE seeds 0/1: 1.03e-5/8.9e-6 -> 9.0e-6/8.6e-6 m), 500 ->
# 600 (seeds 0/1/2: 9.03/8.58/8.92e-6 -> 8.92/8.56/8.83e-6 m); never on the test sets. Measured (issue 33; seeds
# 0/1/2, one pinned core, the other busy; training CPU 732/848/902 s, seed 2 cut by the budget after epoch 569):
# validation RMSE 8.92/8.56/8.83e-6 m (its noise std 8e-6 included), multisine_test 4.60/4.87/4.86e-6 m (median
# 4.86e-6, the issue's <= 5.0e-6 met; 500 epochs: 4.95/5.16/5.06e-6), sine_sweep 1.11e-5/6.2e-6/1.02e-5 m.
defaults:
  - override /data: bouc_wen
  - override /system: noel_schoukens_2016
pipelines: [arx, oe, neural_ss]   # the linear baselines beside it (issue 31: in every comparison)
catalog:
  neural_ss:
    linear: {orders: [3]}
    networks: {hidden: 16, na: 15, nb: 15, encoder_hidden: 16, activation_f: tanh, activation_h: tanh}
    training:
      horizon: 100
      batch_size: 128
      batches_per_epoch: 100
      epochs: 600
      lr: 3.0e-3
      lr_final: 1.0e-5
      patience: 600
      validation_fraction: 0.25
      time_budget_s: 3600
      cpu_budget_s: 900
      average_period: ${data.multisine.samples_per_period}
pipeline_timeout_s: 3600
analysis:
  loop_set: sine_sweep
