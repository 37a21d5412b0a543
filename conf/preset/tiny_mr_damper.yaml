# experiment=tiny with data=mr_damper: short records.
n_samples: 900
n_identification: 500
sets: {sine_3hz_duration: 1.0, sine_1hz_duration: 2.0, loading_unloading_period: 2.0, loading_unloading_cycles: 2.0}
