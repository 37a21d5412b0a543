# Linear baseline: output-error model, the ARX of the orders chosen as for `arx` refined by simulation error
# (the refinement part, mode simulation, safeguarded). Mirrors workbench.pipelines.linear.OEPipeline; every value
# here equals the constructor's default (tests/unit/test_conventions.py).
defaults:
  - oe_schema
  - _self_
name: oe
ylag: 4
xlag: 4
constant: true
holdout: 0.2
tol: 0.01
refinement:
  mode: simulation
