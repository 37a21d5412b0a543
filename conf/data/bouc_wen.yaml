# The Noël & Schoukens (2016) Bouc–Wen oscillator benchmark (docs/design.md); mirrors workbench.data.BoucWenData.
# Training multisine periods: identification + a held-out validation period (noise std 8e-6 m on them only);
# test sets multisine_test (new phases) and sine_sweep, noise-free.
defaults:
  - bouc_wen_schema
  - _self_
params: ${system.params}   # needs system=noel_schoukens_2016 (experiment=bouc_wen selects it)
fs: 750.0
upsample: 20
multisine:                # Multisine: the training record's and multisine_test's excitation
  samples_per_period: 8192
  n_periods: 5
  validation_periods: 1
  transient_periods: 1
  test_periods: 1
  band: [5.0, 150.0]
  rms: 50.0
sweep:                    # Sweep: sine_sweep, f0..f1 Hz at rate Hz/s, amplitude N
  f0: 5.0
  f1: 150.0
  rate: 5.0
  amplitude: 50.0
noise_std: 8.0e-6
aux: [z]
scaling: maxabs
validation: [validation, multisine_test, sine_sweep]
training_record: null   # null: simulated; benchmark: the measured training record (workbench/data/records); or a CSV path (u, y)
