"""Bounding structures of the paper's examples and of its identified model (19) (``workbench.app.main``).

python experiments/bounding_structure.py [model_19.family.values=[-0.6,-0.3]]
"""

from workbench.app.main import bounding_structure_main

if __name__ == "__main__":
    bounding_structure_main()
