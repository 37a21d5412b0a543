"""Figures for papers (PDF and PNG; the optional extra ``pip install -e '.[figures]'``): ``workbench.app.figures``.

python experiments/figures.py RUN                  # RUN/figures/: outputs, loops, bounding structures, errors
python experiments/figures.py multirun/DATE/TIME   # the sweep's metric plots against the real swept values
python experiments/figures.py RUN RUN ... --out figures/   # the metric plots of runs compared
"""

import sys

from workbench.app.figures import main

if __name__ == "__main__":
    sys.exit(main())
