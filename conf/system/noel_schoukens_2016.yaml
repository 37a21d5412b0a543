# Bouc–Wen oscillator of the Noël & Schoukens (2016) hysteretic benchmark (SI units; docs/design.md).
defaults:
  - system_schema
  - _self_
name: noel_schoukens_2016
params: {m_L: 2.0, c_L: 10.0, k_L: 5.0e+4, alpha: 5.0e+4, beta: 1.0e+3, gamma: 0.8, delta: -1.1, nu: 1.0}
