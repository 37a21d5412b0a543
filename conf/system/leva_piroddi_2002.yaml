# Spencer-form Bouc–Wen MR damper, parameters of Leva & Piroddi (2002) (the paper's data).
defaults:
  - system_schema
  - _self_
name: leva_piroddi_2002
params: {c0a: 20.2, c0b: 2.68, k0: 15.0, c1a: 350.0, c1b: 70.7, k1: 5.37, x0: 0.0,
         alpha_a: 44.9, alpha_b: 638.0, gamma: 39.3, beta: 39.3, A: 47.2, n: 2.0, eta: 251.0}
