"""Find and compare runs across days: the run index (``workbench.app.runs``).

python experiments/runs.py list --where 'data.output_noise>0' --where 'cluster.random.rrse<0.05'
python experiments/runs.py show RUN
python experiments/runs.py compare RUN RUN ... [--recording compare.rrd]
python experiments/runs.py prune --failed            # a dry run; --yes removes
python experiments/runs.py index --rebuild           # from the run directories (the source of truth)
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

    launch("workbench.app.runs", "main")
