# Neural state-space model trained on the simulation error, with an encoder of the initial state (torch;
# Beintema, Schoukens & Tóth 2021). Mirrors workbench.pipelines.neural_ss.NeuralSSPipeline and its parts (their
# docstrings document every key; every value here equals the constructor's default, tests/unit/test_conventions.py).
# Examples:
#   catalog.neural_ss.linear.orders=[3]                  the state order fixed at 3 (default: 1, the damper's)
#   catalog.neural_ss.linear.orders=[1,2,3,4]            the order chosen by the linear start on the held-out tail
#   catalog.neural_ss.networks.hidden=32                 32 units in f and in h
#   catalog.neural_ss.networks.activation_h=tanh         tanh units in the output map h (default relu)
#   catalog.neural_ss.training.time_budget_s=120         stop training after 120 s, keep the best model (null: none)
defaults:
  - neural_ss_schema
  - _self_
name: neural_ss
seed: ${seed}
device: cpu
linear:                  # LinearInit (orders: [1] by default: one state, chosen on the damper's held-out tails)
  max_nfev: 100
networks:                # Networks
  hidden: 16
  na: 10
  nb: 10
  encoder_hidden: 16
  activation_f: tanh     # of f's (state map) units: tanh | relu; tanh is bounded, so a stable A keeps free runs bounded
  activation_h: relu     # of h's (output map) units; both chosen on the damper's held-out tails (docs/design.md, neural baseline)
training:                # SimulationTraining
  horizon: 50
  batch_size: 32
  batches_per_epoch: 20
  epochs: 300           # with patience 100: chosen on the damper's held-out tail (docs/design.md, neural baseline)
  lr: 0.003
  lr_final: 1.0e-05
  clip: 1.0
  patience: 100
  validation_fraction: 0.2
  time_budget_s: 600.0
  cpu_budget_s: null
  average_period: 0
