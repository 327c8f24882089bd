"""The measured tables of docs/ agree with a fresh computation (docs/tables.py generates them).

Every table marked ``<!-- table: NAME -->`` in a page is recomputed and compared cell by cell:
words equal, numbers to the digits printed, round-off within a factor (docs/tables.py). The rule
itself has negative controls: a stale number, a lost bold mark, a flipped sign are caught.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import docs_tables

# the tables were computed optimised, as a user runs docs/tables.py (tests/conftest.py)
pytestmark = pytest.mark.optimized

ROOT = Path(__file__).resolve().parents[1]
tables = docs_tables()


def _marked() -> list[tuple[str, Path, list[str]]]:
    out = []
    for page in tables.pages():
        text = page.read_text()
        lines = text.splitlines()
        for name, a, b in tables.marked_tables(text):
            out.append((name, page, lines[a:b]))
    return out


MARKED = _marked()


def test_this_module_compiles_optimised_and_its_subprocesses_too():
    """The mark's fixture (tests/conftest.py): these recomputations compile with XLA's
    optimisations, like docs/tables.py; the rest of the suite compiles without them."""
    import os

    import jax
    from conftest import _SESSION_UNOPTIMIZED, UNOPTIMIZED

    if not _SESSION_UNOPTIMIZED:
        pytest.skip("the session compiles optimised throughout")
    assert not jax.config.read("jax_disable_most_optimizations")
    assert os.environ[UNOPTIMIZED] == "0"


def test_every_generator_has_its_table_and_every_mark_a_generator():
    names = [name for name, _, _ in MARKED]
    assert sorted(names) == sorted(tables.TABLES), (names, list(tables.TABLES))
    assert all(len(lines) >= 3 for _, _, lines in MARKED)  # header, rule, at least one row


HERE = [(n, p, lines) for n, p, lines in MARKED if n not in tables.COMPARED_IN]

#: Tables whose fresh computation takes more than ~10 s (a 30 000-step discrete-gradient run of
#: the thermoelastic pendulum): marked slow, `python docs/tables.py NAME` prints the same table.
SLOW = {"thermoelastic-pendulum"}


@pytest.mark.parametrize("name, page, printed",
                         [pytest.param(*row, marks=[pytest.mark.slow] if row[0] in SLOW else [])
                          for row in HERE],
                         ids=[f"{p.name}:{n}" for n, p, _ in HERE])
def test_docs_table_matches_a_fresh_computation(name, page, printed):
    problems = tables.check(name)
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("name", sorted(tables.COMPARED_IN))
def test_tables_compared_elsewhere_are_compared_there(name):
    """A table left to the test file that shares its computation is compared in that file."""
    source = (ROOT / tables.COMPARED_IN[name]).read_text()
    assert f'tables.check("{name}"' in source, tables.COMPARED_IN[name]


@pytest.mark.parametrize("printed, fresh, ok", [
    ("1.5e-11", "1.54e-11", True),     # rounds to the printed digits
    ("1.2e-11", "1.5e-11", False),     # a stale number above round-off
    ("0.643", "0.6434", True),
    ("0.643", "0.646", False),
    ("8.7e-04", "8.74e-04", True),
    ("4.9e-15", "3.1e-15", True),      # round-off: the same size, not the same digits
    ("4.9e-15", "9.0e-13", False),     # a hundredfold worse is a regression
    ("0.0e+00", "1.0e-17", True),      # an exact zero against round-off
    ("0.0e+00", "5.0e-15", False),
    ("22 eps", "25 eps", True),
    ("22 eps", "400 eps", False),
    ("-1.0e+00", "1.0e+00", False),    # a sign flip of a failing control
    ("-3.3e-16", "2.0e-16", True),     # the sign of round-off is noise
    ("10 000", "10 000", True),
])
def test_number_rule(printed, fresh, ok):
    assert tables.numbers_agree(printed, fresh) is ok


def test_compare_names_the_cell_that_differs():
    table = tables._table(["method", "error", "failed"],
                          [["dopri8", "1.6e-12", ""], ["broken", "**1.3e+00**", "H null for G"]])
    assert tables.compare(table, table) == []
    stale = [line.replace("1.6e-12", "4.4e-11") for line in table]
    unbold = [line.replace("**1.3e+00**", "1.3e+00") for line in table]
    words = [line.replace("H null for G", "") for line in table]
    for other in (stale, unbold, words):
        (problem,) = tables.compare(other, table)
        assert problem.startswith(("row 2", "row 3"))
    assert tables.compare(table[:-1], table) == ["3 rows printed, 4 computed"]  # lines
