# @package _global_
# Ten seeds of the default comparison (the README's results table):
# python experiments/compare.py -m experiment=seeds
hydra:
  sweeper:
    params:
      seed: range(10)
