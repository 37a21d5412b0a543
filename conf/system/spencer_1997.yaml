# Spencer et al. (1997) parameter set.
defaults:
  - system_schema
  - _self_
name: spencer_1997
params: {c0a: 21.0, c0b: 3.50, k0: 46.9, c1a: 283.0, c1b: 2.95, k1: 5.00, x0: 14.3,
         alpha_a: 140.0, alpha_b: 695.0, gamma: 363.0, beta: 363.0, A: 301.0, n: 2.0, eta: 190.0}
