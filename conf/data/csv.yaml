# Recorded data: CSV files with a header of named columns (docs/design.md; mirrors workbench.data.CSVData).
# Required: inputs, output, and either `path` (one file, split at n_identification) or
# `identification` (+ `validation: {name: PATH, ...}`, each scaled with the identification set's scales).
# Optional: time_column or dt, aux, units {channel: unit}, loops [[x, y], ...], multi_valued, columns {file: channel}.
# The damper's conveniences live in data=csv_damper.
defaults:
  - csv_schema
  - _self_
scaling: maxabs
