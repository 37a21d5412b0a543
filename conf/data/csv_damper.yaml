# A recorded MR damper (columns t, x, E, F): the paper's channels and split (Martins & Aguirre 2016, section 4).
defaults:
  - csv
  - _self_
inputs: [E, v, sign(v)]
output: F
aux: [x]
loops: [[x, F], [v, F]]
multi_valued: sign(v)
file:
  time_column: t
  units: {x: cm, v: cm/s, E: V, F: N, t: s}
sets:
  n_identification: 1500
