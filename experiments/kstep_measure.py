"""Measure the k-step predictions of the polynomial pipelines on the default damper data (issue 31):
``python experiments/kstep_measure.py SEED [SEED ...]`` (``workbench.app.kstep_measure``)."""

if __name__ == "__main__":
    # imported in the entry point (a light module), as the other scripts: a Python without the workbench gets
    # one line saying what to run instead (the text of workbench.app.entry.not_installed)
    import sys

    try:
        from workbench.app.entry import launch
    except ModuleNotFoundError as exc:
        sys.exit(
            f"{exc}: this Python ({sys.executable}) lacks the workbench; run .venv/bin/python {sys.argv[0]} "
            "(Python 3.11), or set it up first: python3 -m venv .venv && .venv/bin/pip install -e ."
        )

    launch("workbench.app.kstep_measure", "main")
