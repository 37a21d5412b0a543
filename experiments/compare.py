"""Side-by-side comparison of the classical, cluster-based, simulation-error (sem) and RBF pipelines (``workbench.app.main``).

python experiments/compare.py                       # the default damper data, all four
python experiments/compare.py pipelines=[cluster,cluster_bic] data.output_noise=0.1
python experiments/compare.py -m seed=0,1,2 data.output_noise=0,0.05,0.1 hydra/launcher=joblib
"""

if __name__ == "__main__":
    # imported in the entry point (a light module): a worker process of ``pipeline_jobs`` (spawn) runs this
    # file as its main module under another name and needs none of the application; a Ctrl-C during the
    # imports is one line and exit 130; a Python without the workbench gets one line saying what to run
    # instead (the text of workbench.app.entry.not_installed)
    import sys

    try:
        from workbench.app.entry import launch
    except ModuleNotFoundError as exc:
        sys.exit(
            f"{exc}: this Python ({sys.executable}) lacks the workbench; run .venv/bin/python {sys.argv[0]} "
            "(Python 3.11), or set it up first: python3 -m venv .venv && .venv/bin/pip install -e ."
        )

    launch("workbench.app.main", "compare_main")
