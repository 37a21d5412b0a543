# Sinusoid-only variant: the random record only identifies; validation on the paper's sines.
defaults:
  - mr_damper
  - _self_
validation: [sine_3hz, sine_1hz]
n_samples: 1500
