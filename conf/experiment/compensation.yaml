# @package _global_
# Hysteresis compensation (docs/design.md, "Control"): identify as usual, then invert every model for the
# voltage E and drive the Spencer damper simulator with its commands and the measured motion, in feedback
# mode (the model's past outputs are the plant's measured forces) and pure feedforward; baselines passive-off,
# passive-on, constant E and the static inverse. Every key mirrors workbench.runs.compensation.CompensationSettings.
pipelines: [arx, oe, classical, cluster, sem, rbf, neural_ss]
compensation:
  command: E
  e_max: 2.25                          # V: the actuator's range [0, e_max] (the recipe's e_clip)
  rate_limits: [null, 100.0, 50.0, 25.0]   # V/s candidates, one chosen per model and mode on the validation reference
  modes: [feedback, feedforward]
  duration: 5.0                        # s per demand
