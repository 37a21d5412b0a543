"""The README's library example runs as written."""
import re

from ..conftest import ROOT


def test_readme_python_example_runs(capsys):
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README has no python example"
    ns: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), ns)  # noqa: S102 - our own documentation
    out = capsys.readouterr().out
    assert "x1 = E, x2 = v, x3 = sign(v)" in out
    H = ns["H"]
    assert set(H.branches) == {"loading", "unloading"} and H.branches["loading"].y.shape[0] == 41
    assert ns["res"].chosen_size >= 4
