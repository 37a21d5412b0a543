# Recorded data: a CSV with a header of named columns. Set data.path (and the column names).
defaults:
  - csv_schema
  - _self_
path: ???
time_column: t
inputs: [E, v, sign(v)]
output: F
aux: [x]
n_identification: 1500
scaling: maxabs
