"""Start-up: ``import workbench.narx`` in a fresh interpreter (issue 16's target <= 0.3 s).

Three fresh ``python -c`` subprocesses per round, interleaved: the target
(``import workbench.narx``), the reference ``import numpy`` (an import of the
same kind: interpreter start-up plus a compiled package), and a bare
interpreter (``pass``). ``ratio_to_numpy_import`` = min / min is gated;
``import_s`` = min(target) - min(bare interpreter) is the import's own cost
(compared with the target, information only). The subprocesses inherit this
process's environment (``PYTHONPATH``), so they import the tree under test.
"""

from __future__ import annotations

from benchtools import subprocess_ref

IMPORT = "import workbench.narx"
ROUNDS = 7


def test_bench_import_narx(benchmark, interleaved) -> None:
    target = subprocess_ref(IMPORT)
    interleaved.run(
        target.fn,
        {
            "numpy_import": subprocess_ref("import numpy"),
            "bare": subprocess_ref("pass", "python -c pass (interpreter start-up)"),
        },
        rounds=ROUNDS,
    )
    net = interleaved.target.best_cpu - interleaved.refs["bare"].best_cpu
    interleaved.report(
        {"ratio_to_numpy_import": "numpy_import"}, statement=IMPORT, import_s=net, target_s=0.3, meets_target=net <= 0.3
    )
