"""Bounding structures of the paper's examples and of its identified model (19) (``workbench.app.main``).

python experiments/bounding_structure.py [model_19.family.values=[-0.6,-0.3]]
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

    launch("workbench.app.main", "bounding_structure_main")
