# @package _global_
# The Noël & Schoukens (2016) Bouc–Wen benchmark (docs/design.md): every pipeline of the default list with
# settings for a second-order system. Settings were chosen on the `validation` period of the training multisine only,
# never on the test sets (multisine_test, sine_sweep).
defaults:
  - override /data: bouc_wen
  - override /system: noel_schoukens_2016
catalog:
  # From two settings searches (experiment=bouc_wen_tune: Optuna, each trial scored by the mean validation
  # free-run RRSE over realizations 0-2; record in docs/results.md, "Settings searches"). The first (20 trials over
  # ylag 2-7, u lags 0..2-7, <= 20-65 terms, the output functions' degree 1-4) found ylag 7, u lags 0..6, <= 60
  # terms, degree 3: 0.0362 (the former setting, ylag 4, u lags 0..4, <= 40 terms, chosen on realization 0 alone:
  # 0.0879); its best lay on the boundary of the ranges, so the second (8 trials over ylag 6-9, u lags 0..4-9,
  # <= 50-90 terms, degree 3) widened them: ylag 9, u lags 0..9, <= 90 terms, 0.0337 (worst realization 0.0356).
  # Lags 0..9 of u (direct feedthrough u(k)) and 1..9 of y, degree 3, AIC picks the size, with the output's
  # increments (sign(Δy), |Δy| at lag 1 times monomials up to degree 3; docs/design.md, "Output-driven
  # hysteresis") and simulation-error refinement.
  classical:
    ylag: 9
    xlag: {min: 0, max: 9}
    degree: 3
    # size by AIC, not by the held-out tail (selection.choice: criterion). Chosen on the `validation` period over
    # realizations 0-4 (docs/results.md; with the former setting): validation RMSE median / worst, criterion 3.35 / 7.31e-5 m, held-out
    # choice (the default elsewhere) 4.94 / 7.01e-5 m -- the held-out choice scores the candidates before the
    # refinement, which helps the larger models most; the same for cluster and sem below
    selection: {n_terms: 90, choice: criterion}
    output_functions: {functions: [sign_dy, abs_dy], lags: 1, degree: 3}
    # edge_limit 0: no edge-amplification test in the refinement's safeguard here (the test sets stay inside the
    # training range; over realizations 0-4 the test refused one refinement, seed 4's, whose validation RRSE it
    # raised 0.043 -> 0.103; the same for cluster and sem below; docs/results.md)
    refinement: {mode: simulation, edge_limit: 0}
  # lags: all — the unit-delayed pool cannot hold a second-order model (2 terms, validation RMSE 5.7e-4 m
  # against 1.6e-4 m with every lag of the genuine clusters, on the validation period)
  # output functions as for classical: the cluster y*abs_dy is genuine (validation RMSE 7.2e-5 m; the linear
  # clusters alone gave 1.6e-4 m)
  cluster:
    ylag: 6
    xlag: 6
    degree: 3
    selection: {n_order: 40, lags: all, choice: criterion}   # validation median 7.68e-5 m (held-out: 10.8e-5)
    output_functions: {functions: [sign_dy, abs_dy], lags: 1, degree: 3}
    refinement: {edge_limit: 0}
  cluster_bic: {ylag: 6, xlag: 6, degree: 3, selection: {n_order: 40}}
  rbf: {ylag: 6, xlag: 6, one_step: {epochs: 20, batch_size: 512}, free_run: {epochs: 5}}
  # with the output functions as for classical and refinement: validation RMSE 3.75e-5 m (6.00e-5 without both)
  sem:
    ylag: 6
    xlag: {min: 0, max: 6}
    degree: 3
    # initial: best -- the search from the empty model and from the linear output lags y(k-1..k-6), the one of the
    # lower criterion kept: validation RMSE over realizations 0-4 and the measured record, median / worst 3.97 /
    # 6.14e-5 m, no divergence on any record; from the empty model alone 5.26 / 47.7e-5 m (the measured record's
    # search never adds an output lag in 120 steps and its model diverges on the multisine test)
    selection: {n_max: 30, prerank: 60, choice: criterion, initial: best}   # (empty start: validation median / worst over 0-4 3.42 / 9.05e-5 m; held-out: 4.34 / 52.6e-5)
    output_functions: {functions: [sign_dy, abs_dy], lags: 1, degree: 3}
    refinement: {mode: simulation, edge_limit: 0}
  # 30 epochs, not the default's 300 (chosen on the damper): 30 take 3.5 s here, ~2x a damper epoch each, and
  # this run's budget is 60 s; full size: experiment=bouc_wen_neural
  neural_ss:   # 3 states (what the linear start chose from 1..4) and tanh in both networks, as bouc_wen_neural
    linear: {orders: [3]}
    networks: {activation_f: tanh, activation_h: tanh}
    training: {epochs: 30, patience: 10}
  # the linear baselines on the lags the others search: 1..6 of y, 0..6 of u (direct feedthrough u(k))
  arx: {ylag: 6, xlag: {min: 0, max: 6}}
  oe: {ylag: 6, xlag: {min: 0, max: 6}}
analysis:
  loop_set: sine_sweep
