"""One docstring style across ``workbench`` (numpydoc, as :mod:`workbench.pipelines.parts`).

Two checks, both by reading the source with :mod:`ast` (nothing is imported):

- every public definition of a package in :data:`DOCUMENTED` has a docstring: the public modules (a file whose
  name does not start with ``_``, and every ``__init__.py``), and in them every class, function and method whose
  name does not start with ``_`` (properties included; a property's setter and ``typing.overload`` stubs are
  exempt, and so are dunder methods such as ``__init__``, whose parameters the class docstring documents);
  classes and functions nested in a function are not public;
- no docstring anywhere in ``workbench`` uses Google-style sections (a line ``Args:``, ``Returns:``,
  ``Raises:`` ...); numpydoc's ``Parameters`` / ``Returns`` / ``Raises`` headings underlined by dashes are
  the style.

Run as a script (``python tests/unit/test_docstrings.py [-v]``) it prints the count of undocumented public
definitions of every package (``-v``: each of them).
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

import pytest

WORKBENCH = Path(__file__).resolve().parents[2] / "workbench"
#: the packages whose public definitions must all have a docstring: every package of the workbench
DOCUMENTED = [
    "analysis",
    "app",
    "control",
    "core",
    "data",
    "figures",
    "narx",
    "neural",
    "pipelines",
    "rbf",
    "runs",
    "systems",
    "tracking",
]
#: a Google-style section heading on a line of its own
GOOGLE_SECTION = re.compile(
    r"^\s*(Args|Arguments|Returns|Raises|Yields|Attributes|Examples?|Notes|Keyword Args):\s*$", re.MULTILINE
)


def _public_module(path: Path) -> bool:
    return path.name == "__init__.py" or not path.name.startswith("_")


def _exempt(node: ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef) -> bool:
    """A property's setter or deleter, or a ``typing.overload`` stub."""
    for d in node.decorator_list:
        if isinstance(d, ast.Attribute) and d.attr in ("setter", "deleter"):
            return True
        if (isinstance(d, ast.Name) and d.id == "overload") or (isinstance(d, ast.Attribute) and d.attr == "overload"):
            return True
    return False


def undocumented(package: str) -> list[str]:
    """``path:line name`` of every public definition of ``workbench.<package>`` without a docstring."""
    missing = []
    if not (WORKBENCH / package / "__init__.py").is_file():
        raise ValueError(f"no package workbench.{package}")  # a renamed package is not vacuously documented
    for path in sorted((WORKBENCH / package).rglob("*.py")):
        if not _public_module(path):
            continue
        rel = path.relative_to(WORKBENCH.parent)
        tree = ast.parse(path.read_text(encoding="utf-8"))
        if ast.get_docstring(tree) is None:
            missing.append(f"{rel}:1 (module)")

        def walk(body: list[ast.stmt], owner: str, rel: Path = rel) -> None:
            for node in body:
                if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                    continue
                if node.name.startswith("_") or _exempt(node):
                    continue
                name = f"{owner}{node.name}"
                if ast.get_docstring(node) is None:
                    missing.append(f"{rel}:{node.lineno} {name}")
                if isinstance(node, ast.ClassDef):
                    walk(node.body, f"{name}.", rel)

        walk(tree.body, "")
    return missing


def google_sections() -> list[str]:
    """``path:line heading`` of every Google-style section heading in a docstring of ``workbench``."""
    found = []
    for path in sorted(WORKBENCH.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if not isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                continue
            doc = ast.get_docstring(node, clean=False)
            if doc is None:
                continue
            start = node.body[0].lineno
            for match in GOOGLE_SECTION.finditer(doc):
                line = start + doc.count("\n", 0, match.start())
                found.append(f"{path.relative_to(WORKBENCH.parent)}:{line} {match.group(0).strip()}")
    return found


@pytest.mark.parametrize("package", DOCUMENTED)
def test_every_public_definition_has_a_docstring(package):
    missing = undocumented(package)
    assert not missing, f"{len(missing)} public definitions without a docstring:\n" + "\n".join(missing)


def test_no_google_style_sections():
    found = google_sections()
    assert not found, "Google-style sections (use numpydoc: 'Parameters' over '----------'):\n" + "\n".join(found)


if __name__ == "__main__":
    packages = sorted(p.name for p in WORKBENCH.iterdir() if (p / "__init__.py").exists())
    total = 0
    for package in packages:
        missing = undocumented(package)
        total += len(missing)
        print(f"{package:12s} {len(missing):4d}")
        if "-v" in sys.argv:
            for m in missing:
                print("    " + m)
    print(f"{'total':12s} {total:4d}")
    for g in google_sections():
        print("google:", g)


def test_every_package_is_checked():
    packages = sorted(p.parent.name for p in WORKBENCH.glob("*/__init__.py"))
    assert packages == sorted(DOCUMENTED)
