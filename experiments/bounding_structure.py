"""Bounding structures of the paper's examples and of its identified model (19) (``workbench.app.main``).

python experiments/bounding_structure.py [model_19.family.values=[-0.6,-0.3]]
"""

if __name__ == "__main__":
    # imported here: a worker process of ``pipeline_jobs`` (spawn) runs this file as its main module under another
    # name and needs none of the application; a Ctrl-C during the imports is one line and exit 130, a Python
    # without the workbench one line saying what to run (experiments/_launch.py)
    from _launch import launch

    launch("workbench.app.main", "bounding_structure_main")
