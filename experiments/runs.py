"""Find and compare runs across days: the run index (``workbench.app.runs``).

python experiments/runs.py list --where 'data.output_noise>0' --where 'cluster.random.rrse<0.05'
python experiments/runs.py show RUN
python experiments/runs.py compare RUN RUN ... [--recording compare.rrd]
python experiments/runs.py prune --failed            # a dry run; --yes removes
python experiments/runs.py index --rebuild           # from the run directories (the source of truth)
"""

import sys

from workbench.app.runs import main

if __name__ == "__main__":
    sys.exit(main())
