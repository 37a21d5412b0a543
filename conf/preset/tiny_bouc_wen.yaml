# experiment=tiny with data=bouc_wen: 1024-sample periods, a fast sweep.
samples_per_period: 1024
n_periods: 3
sweep_rate: 50.0
