# Reproduce the paper's bounding-structure examples and its model (19):
#   python experiments/bounding_structure.py [model_19.family.values=[-0.6,-0.3]]
# Every key is typed by app.schema.BoundingStructureConf (an unknown key or a bad value fails by name, before
# anything is computed); the values equal the schema's defaults (tests/unit/test_conventions.py).
defaults:
  - bounding_structure_schema
  - data: mr_damper
  - system: leva_piroddi_2002
  - tracking: rerun
  - _self_

seed: 0
output_dir: null         # default: Hydra's run directory
n_random_models: 50      # Propositions 3.1/3.2: closed forms vs the root solver (>= 1)
examples:
  omegas: [1.0, 0.1]        # the loops of Examples 3.1 and 3.2
  rih_omegas: [0.5, 0.1, 0.02, 0.004]
  periods: 4.0
model_19:
  local_memory_window: 25   # samples after a reversal of x counted as "near"
  family:                   # Fig. 9(b): the loop for several values of one parameter
    term: y(k-1)*x2(k-1)*x3(k-1)   # a term of model (19)
    values: [-0.6, -0.4407, -0.3, -0.15]
    set: sine_1hz                  # a validation record of the data

hydra:
  job:
    name: bounding_structure   # the entry point lives in workbench.app.main
    chdir: false
  run:
    dir: outputs/bounding_structure/${now:%Y-%m-%d_%H-%M-%S}
