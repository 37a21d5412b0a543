# The paper's damper recipe (Martins & Aguirre 2016, section 4; docs/design.md); mirrors workbench.data.MRDamperData.
defaults:
  - mr_damper_schema
  - _self_
params: ${system.params}
dt: 0.002
n_samples: 4000
n_identification: 1500
inputs: [E, v, sign(v)]
output_noise: 0.05
input_noise: 0.0
scaling: maxabs
validation: [random, sine_3hz, sine_1hz, loading_unloading]
simulation:               # Simulation: the warm-up (s) before every record, the integrator, the random record's drives
  transient: 1.0
  cutoff_hz: 6.0
  x_std: 0.35
  e_mean: 1.1
  e_std: 0.4
  e_clip: [0.0, 2.25]
sets:                     # DamperSets: the sine and loading-unloading records (s), noise on the validation sets
  noise_on_validation: false
  sine_3hz_duration: 2.0
  sine_1hz_duration: 3.0
  loading_unloading_period: 10.0
  loading_unloading_cycles: 2.0
