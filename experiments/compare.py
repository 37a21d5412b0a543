"""Side-by-side comparison of the classical, cluster-based, simulation-error (sem) and RBF pipelines (``workbench.app.main``).

python experiments/compare.py                       # the default damper data, all four
python experiments/compare.py pipelines=[cluster,cluster_bic] data.output_noise=0.1
python experiments/compare.py -m seed=0,1,2 data.output_noise=0,0.05,0.1 hydra/launcher=joblib
"""

if __name__ == "__main__":
    # imported here: a worker process of ``pipeline_jobs`` (spawn) runs this file as its main module under another
    # name and needs none of the application; a Ctrl-C during the imports is one line and exit 130, a Python
    # without the workbench one line saying what to run (experiments/_launch.py)
    from _launch import launch

    launch("workbench.app.main", "compare_main")
