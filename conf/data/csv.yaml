# Recorded data: CSV files with a header of named columns (docs/design.md; mirrors workbench.data.CSVData).
# Required: inputs, output, and either `path` (one file, split at sets.n_identification) or
# `identification` (+ `validation: {name: PATH, ...}`, each scaled with the identification set's scales).
# Optional: aux, loops [[x, y], ...], multi_valued; how the files are read, `file`: time_column or dt,
# units {channel: unit}, columns {file: channel}, delimiter; how the sets are made, `sets`: n_identification,
# validation_fraction, noise_on_validation, scaling. The damper's conveniences live in data=csv_damper.
defaults:
  - csv_schema
  - _self_
sets:
  scaling: maxabs
