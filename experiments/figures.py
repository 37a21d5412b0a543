"""Figures for papers (PDF and PNG; the optional extra ``pip install -e '.[figures]'``): ``workbench.app.figures``.

python experiments/figures.py RUN                  # RUN/figures/: outputs, loops, bounding structures, errors
python experiments/figures.py multirun/DATE/TIME   # the sweep's metric plots against the real swept values
python experiments/figures.py RUN RUN ... --out figures/   # the metric plots of runs compared
"""

if __name__ == "__main__":
    # imported here: a worker process of ``pipeline_jobs`` (spawn) runs this file as its main module under another
    # name and needs none of the application; a Ctrl-C during the imports is one line and exit 130, a Python
    # without the workbench one line saying what to run (experiments/_launch.py)
    from _launch import launch

    launch("workbench.app.figures", "main")
