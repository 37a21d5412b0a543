"""Figures for papers (PDF and PNG; the optional extra ``pip install -e '.[figures]'``): ``workbench.app.figures``.

python experiments/figures.py RUN                  # RUN/figures/: outputs, loops, bounding structures, errors
python experiments/figures.py multirun/DATE/TIME   # the sweep's metric plots against the real swept values
python experiments/figures.py RUN RUN ... --out figures/   # the metric plots of runs compared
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

    launch("workbench.app.figures", "main")
