"""Fuzz-style tests of the CSV loader and of term parsing: malformed input gives a clear
ValueError (never another exception type, never a hang)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from workbench.data import CSVData, CSVFile, read_csv
from workbench.narx import Term, parse_terms
from workbench.narx.terms import Cluster

from ._helpers import no_hang

FUZZ = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture]
)

GOOD = "t,x,E,F\n" + "".join(
    f"{0.01 * k!r},{float(np.sin(k / 5))!r},{float(1 + 0.1 * np.cos(k))!r},{float(np.sin(k / 5 - 0.3))!r}\n"
    for k in range(40)
)
TERM_ALPHABET = "yx123e_k()-^* \t\n.+0A"


# -- terms -----------------------------------------------------------------------------


@FUZZ
@given(st.one_of(st.text(max_size=40), st.text(TERM_ALPHABET, max_size=40)))
def test_term_parse_of_arbitrary_text_is_a_term_or_a_value_error(text):
    with no_hang(2):
        try:
            t = Term.parse(text)
        except ValueError:
            return
    assert Term.parse(str(t)) == t  # whatever is accepted round-trips


@FUZZ
@given(st.text(TERM_ALPHABET, max_size=30))
def test_cluster_parse_of_arbitrary_text(text):
    try:
        c = Cluster.parse(text)
    except ValueError:
        return
    assert Cluster.parse(str(c)) == c


@pytest.mark.parametrize(
    "text",
    [
        "",
        "*",
        "y(k-1)*",
        "*y(k-1)",
        "y(k-1)**x(k-1)",
        "y(k+1)",
        "y(k-1)^0",
        "y(k-1)^-1",
        "y(k--1)",
        "y(k-1",
        "y k-1)",
        "1y(k-1)",
        "y(k-1)\n",
        "y(k-1)\n*x(k-2)",
        "y(k-\u0663)",
        "y(k-1)^\u0662",
        "y(k-1)/x(k-1)",
        "2*y(k-1)",
        "y(j-1)",
        "ÿ(k-1)",
        "y(k-1)\x00",
    ],
)
def test_malformed_term_strings(text):
    with pytest.raises(ValueError):
        Term.parse(text)


@pytest.mark.parametrize("bad", [None, 3, 1.5, b"y(k-1)", ["y(k-1)"]])
def test_term_parse_of_non_strings(bad):
    with pytest.raises(ValueError, match="term must be a string"):
        Term.parse(bad)


def test_duplicate_terms_are_refused():
    with pytest.raises(ValueError, match="duplicate term 'y\\(k-1\\)\\*x\\(k-2\\)'"):
        parse_terms(["y(k-1)*x(k-2)", "x(k-2)*y(k-1)"])


# -- CSV ---------------------------------------------------------------------------------


def _load(path, **kw):
    """Read every column and build a bundle: the two public entry points."""
    cols = read_csv(path)
    for k in cols:
        cols[k]
    file = CSVFile(time_column="t")
    return CSVData(str(path), file=file, inputs=["E", "v", "sign(v)"], output="F", aux=["x"], **kw).build(0)


def test_good_file_loads(tmp_path):
    p = tmp_path / "good.csv"
    p.write_text(GOOD)
    b = _load(p)
    assert len(b.identification) + len(b.validation["recorded"]) == 40


@FUZZ
@given(st.binary(max_size=400))
def test_random_bytes(tmp_path, data):
    p = tmp_path / "fuzz.csv"
    p.write_bytes(data)
    with no_hang(5):
        try:
            _load(p)
        except ValueError:
            pass


@FUZZ
@given(st.integers(0, len(GOOD)), st.binary(max_size=12), st.integers(0, len(GOOD)))
def test_mutated_good_file(tmp_path, cut, junk, at):
    """Truncations and byte insertions into a valid file."""
    raw = GOOD.encode()[: max(cut, at)]
    raw = raw[:at] + junk + raw[at:]
    p = tmp_path / "mut.csv"
    p.write_bytes(raw)
    with no_hang(5):
        try:
            _load(p)
        except ValueError:
            pass


MALFORMED = {
    "empty file": ("", "empty file"),
    "only a newline": ("\n", "0 data rows"),
    "header only": ("t,x,E,F\n", "0 data rows"),
    "one row": ("t,x,E,F\n0,1,1,1\n", "1 data rows"),
    "truncated last line": (GOOD.rsplit(",", 2)[0] + "\n", "has 2 fields, the header has 4"),
    "too many columns": (
        GOOD.replace("\n", ",7\n", 3).split("\n", 1)[0] + "\n" + GOOD.split("\n", 1)[1].replace("\n", ",7\n", 1),
        "fields, the header has",
    ),
    "too few columns": ("t,x,E,F\n0,1,1\n0.1,1,1\n", "has 3 fields, the header has 4"),
    "blank line inside": (GOOD.replace("\n", "\n\n", 5), "has 0 fields"),
    "non-numeric": (GOOD.replace("0.1,", "zero point one,", 1), "non-numeric value 'zero point one'"),
    "nan": (GOOD.split("\n", 2)[0] + "\n0.0,nan,1,1\n" + GOOD.split("\n", 2)[2], "non-finite value 'nan'"),
    "inf": (GOOD.split("\n", 2)[0] + "\n0.0,1,inf,1\n" + GOOD.split("\n", 2)[2], "non-finite value 'inf'"),
    "huge number": (GOOD.split("\n", 2)[0] + "\n0.0,1e400,1,1\n" + GOOD.split("\n", 2)[2], "non-finite value '1e400'"),
    "duplicate header": (GOOD.replace("t,x,E,F", "t,x,x,F", 1), "duplicate column name"),
    "empty header cells": (GOOD.replace("t,x,E,F", "t,,,F", 1), "duplicate column name"),
    "missing column": (GOOD.replace("t,x,E,F", "t,x,Volt,F", 1), "missing column 'E'"),
    "oversized field": ("t,x,E,F\n" + "1" * 200_000 + ",1,1,1\n", "malformed CSV"),
    "NUL byte": (GOOD.replace("0.01,", "0.0\x001,", 1), "non-numeric"),
    "latin-1 bytes": (None, "not a UTF-8 text file"),
    "unterminated quote": ('t,x,E,F\n0,"1,1,1\n0.1,1,1,1\n', "fields, the header has 4"),
    "non-uniform time": (GOOD.replace("\n0.02,", "\n0.025,", 1), "non-uniform time steps"),
    "decreasing time": ("t,x,E,F\n" + "".join(f"{-k},{k},1,{k}\n" for k in range(5)), "not increasing"),
}


@pytest.mark.parametrize("case", list(MALFORMED))
def test_malformed_csv_gives_a_clear_value_error(tmp_path, case):
    text, match = MALFORMED[case]
    p = tmp_path / "bad.csv"
    if text is None:
        p.write_bytes(GOOD.replace("E", "\xc9").encode("latin-1"))
    else:
        p.write_text(text, encoding="utf-8", newline="")
    with no_hang(5), pytest.raises(ValueError, match=match) as exc:
        _load(p)
    assert (
        type(exc.value) is ValueError
        and str(p) in str(exc.value)
        or "dt" in str(exc.value)
        or "split" in str(exc.value)
    ), f"message does not name the file: {exc.value}"


def test_byte_order_mark_is_not_part_of_the_first_name(tmp_path):
    p = tmp_path / "bom.csv"
    p.write_bytes(b"\xef\xbb\xbf" + GOOD.encode())
    assert list(read_csv(p))[0] == "t"
    _load(p)


def test_crlf_and_trailing_blank_lines_are_accepted(tmp_path):
    p = tmp_path / "crlf.csv"
    p.write_bytes(GOOD.replace("\n", "\r\n").encode() + b"\r\n\r\n")
    assert read_csv(p).n_rows == 40


def test_missing_file_is_an_os_error(tmp_path):
    """Not malformed input: the standard FileNotFoundError (the experiment turns it into a
    one-line ConfigError)."""
    with pytest.raises(FileNotFoundError):
        read_csv(tmp_path / "nope.csv")
