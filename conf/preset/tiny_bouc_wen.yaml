# experiment=tiny with data=bouc_wen: 1024-sample periods, a fast sweep.
multisine: {samples_per_period: 1024, n_periods: 3}
sweep: {rate: 50.0}
