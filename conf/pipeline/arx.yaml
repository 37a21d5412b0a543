# Linear baseline: ARX by least squares on the same NARX inputs, orders (ylag, xlag) chosen by free-run error on
# the held-out last 20 % of the identification record, then refitted on all of it (docs/design.md, "Linear
# baselines"). Mirrors workbench.pipelines.linear.ARXPipeline; every value here equals the constructor's default
# (tests/unit/test_conventions.py). Example: catalog.arx.xlag={min:0,max:6} (direct feedthrough x(k)).
defaults:
  - arx_schema
  - _self_
name: arx
ylag: 4          # orders na = 1..4 searched
xlag: 4          # orders nb = 1..4 searched (one for every input)
constant: true
holdout: 0.2     # share of the identification record that judges the orders
tol: 0.01        # the smallest order within 1 % of the best held-out free-run RRSE
refinement:
  mode: none
