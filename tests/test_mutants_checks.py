"""The structure report's text, written to kill mutants of metriplectic.checks.

A report is built here from hand-made rows (no system is compiled), and its table is compared
with the layout written out by hand: the title, the header, a rule of dashes exactly as long as
the longest line, one line per axiom and the verdict.
"""

from __future__ import annotations

import numpy as np

from metriplectic.checks import CheckRow, StructureReport


def _report(names=(), passed=(True, False)):
    rows = (CheckRow("antisymmetry", 1.5e-16, 1e-10, passed[0], "J = -J^T"),
            CheckRow("casimir", 2.0e-3, 1e-10, passed[1], "J grad S = 0"))
    return StructureReport(rows, states=np.zeros((4, 3)), rtol=1e-10, system_name="toy",
                           names=tuple(names), dim=3)


def test_table_layout_is_the_documented_one():
    text = _report().format_table().splitlines()
    assert text == [
        "structure check of toy: 3 components, 4 samples, rtol 1e-10 (dense)",
        "axiom         residual   criterion  result  meaning",
        "-" * 56,  # as long as the longest line, the casimir row
        "antisymmetry  1.500e-16  <= 1e-10   pass    J = -J^T",
        "casimir       2.000e-03  <= 1e-10   FAIL    J grad S = 0",
        "1 of 2 axioms fail: casimir",
    ]


def test_component_names_are_listed_only_when_given():
    assert ": 3 components, " in _report().format_table().splitlines()[0]
    named = _report(names=("q", "p", "s")).format_table().splitlines()[0]
    assert ": 3 components ['q', 'p', 's'], " in named
    assert _report(passed=(True, True)).format_table().splitlines()[-1] == "all axioms pass"


def test_report_json_holds_plain_floats():
    report = StructureReport(_report().rows, states=np.arange(6).reshape(2, 3), dim=3)
    d = report.to_dict()
    assert d["states"] == [[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]]
    assert all(type(x) is float for row in d["states"] for x in row)  # JSON numbers as floats
    assert d["failed"] == ["casimir"] and d["n_samples"] == 2 and d["dim"] == 3


def test_probe_count_must_be_an_integer_of_at_least_two():
    import pytest

    from metriplectic import check_structure
    from metriplectic.zoo.rigid_body import rigid_body

    system = rigid_body([10.0, 5.0, 1.0], 0.1)
    for bad in (2.5, True, 1):
        with pytest.raises(ValueError, match="n_probes: expected an integer >= 2"):
            check_structure(system, n_probes=bad)


def test_lowest_eigenvalue_ratio_of_non_finite_row_norms_is_nan():
    """A sample whose metric rows overflowed has no ratio: NaN (the check reports it as a
    failure), not an exception, and no eigenproblem is attempted."""
    from metriplectic.probes import lowest_eigenvalue_ratio
    from metriplectic.zoo.rigid_body import rigid_body

    system = rigid_body([10.0, 5.0, 1.0], 0.1)
    z = np.array([0.1, 1.0, 0.1])
    assert np.isnan(lowest_eigenvalue_ratio(system, z, np.array([1.0, np.inf, 1.0]), 0))
    assert lowest_eigenvalue_ratio(system, z, np.zeros(3), 0) == 0.0  # a zero metric
