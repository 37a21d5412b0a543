"""Command-line overrides as a user writes them (docs/design.md, "Config").

Hydra's override grammar reads ``name(...)`` as a call of one of its functions (``choice``, ``range``, …), so
``data.inputs=[E,v,sign(v)]`` fails with ``Unknown function 'sign'``. A channel expression of the data
(``sign(v)``, ``abs(v)``, ``diff(x)``) is never one of those functions: :func:`quote_channel_expressions` quotes
each outermost ``name(...)`` whose name is not a Hydra function before Hydra parses the command line, so the
natural spelling and the quoted one (``"data.inputs=[E,v,'sign(v)']"``) mean the same. A tab name given to
``tracking.active_tab`` (``"selection & training"``: ``&`` is not in the grammar's unquoted strings) is quoted whole.
"""

from __future__ import annotations

from collections.abc import Sequence

#: the functions of Hydra 1.3's override grammar (``OverridesParser.create().functions``): left as calls
HYDRA_FUNCTIONS = frozenset({"bool", "choice", "float", "glob", "int", "interval", "range", "shuffle", "sort", "str",
                             "tag", "extend_list"})  # fmt: skip


def _call_end(text: str, start: int) -> int:
    """Index after the parenthesis closing the one at ``text[start]``, or -1 when unbalanced."""
    depth = 0
    for i in range(start, len(text)):
        depth += {"(": 1, ")": -1}.get(text[i], 0)
        if depth == 0:
            return i + 1
    return -1


def _quote_value(value: str) -> str:
    """``value`` with every outermost non-Hydra ``name(...)`` outside quotes wrapped in single quotes."""
    out, i, quote = [], 0, ""
    while i < len(value):
        c = value[i]
        if quote:
            quote = "" if c == quote else quote
        elif c in "'\"":
            quote = c
        elif c.isalpha() or c == "_":
            j = i
            while j < len(value) and (value[j].isalnum() or value[j] == "_"):
                j += 1
            end = _call_end(value, j) if j < len(value) and value[j] == "(" else -1
            if end > 0 and value[i:j] not in HYDRA_FUNCTIONS:
                out.append(f"'{value[i:end]}'")
                i = end
                continue
            out.append(value[i:j])
            i = j
            continue
        out.append(c)
        i += 1
    return "".join(out)


#: keys whose value is a plain name (a recording's tab) that may hold characters Hydra's grammar reads otherwise
NAME_KEYS = frozenset({"tracking.active_tab"})


def quote_channel_expressions(argv: Sequence[str]) -> list[str]:
    """The command line's ``key=value`` overrides with channel expressions quoted (options and
    ``hydra/...=choice`` group selections untouched); an already quoted expression is kept as it is; the
    value of a :data:`NAME_KEYS` key is quoted whole unless it is quoted already or ``null``."""
    quoted = []
    for arg in argv:
        key, sep, value = arg.partition("=")
        if sep and key.lstrip("+~") in NAME_KEYS and value and value[0] not in "'\"" and value != "null":
            quoted.append(f"{key}='{value}'")
            continue
        quoted.append(arg if not sep or arg.startswith("-") or "(" not in value else f"{key}={_quote_value(value)}")
    return quoted
