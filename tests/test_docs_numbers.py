"""Numbers printed in docs/ agree with a fresh computation (so the docs cannot go stale).

Each test parses a table of a docs page and recomputes every entry with the library, comparing
to the number of digits printed.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _table(path: Path, header_start: str) -> list[list[str]]:
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header_start))
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    assert rows, f"no rows under {header_start!r} in {path.name}"
    return rows


def _decimals(text: str) -> int:
    return len(text.split(".")[1]) if "." in text else 0


def _agrees(printed: str, value: float) -> bool:
    """``value`` rounds to ``printed`` (half a unit of the last printed digit, plus slack)."""
    return abs(float(printed) - value) <= 0.5001 * 10.0 ** (-_decimals(printed))


def _cell_matches(cell: str, surface: list[list[float]]) -> bool:
    """A cell such as ``attracting, `-0.005 +- 0.3i``` against computed eigenvalues."""
    (spec,) = re.findall(r"`([^`]*)`", cell)
    re_parts = sorted(v[0] for v in surface)
    im_abs = sorted(abs(v[1]) for v in surface)
    m = re.fullmatch(r"([+-]?[\d.]+) \+- ([\d.]+)i", spec)
    if m:  # a complex pair a +- bi
        return all(_agrees(m.group(1), r) for r in re_parts) and all(
            _agrees(m.group(2), b) for b in im_abs)
    m = re.fullmatch(r"\+-([\d.]+)i", spec)
    if m:  # a centre +- bi
        return all(abs(r) < 1e-12 for r in re_parts) and all(_agrees(m.group(1), b)
                                                            for b in im_abs)
    m = re.fullmatch(r"\+-([\d.]+)", spec)
    if m:  # a real pair +- x
        return _agrees("-" + m.group(1), re_parts[0]) and _agrees(m.group(1), re_parts[1])
    parts = [p.strip() for p in spec.split(",")]
    return all(abs(v[1]) < 1e-12 for v in surface) and all(
        any(_agrees(p, r) for r in re_parts) for p in parts)


def test_rigid_body_equilibria_table():
    from metriplectic.equilibria import rigid_body_equilibria

    rows = _table(DOCS / "rigid-body.md", "| axis (I) |")
    gains = (0.0, 0.1, -0.1)
    computed = {g: {e["axis"]: e for e in rigid_body_equilibria((10, 5, 1), g, 1.0)}
                for g in gains}
    assert len(rows) == 3
    for row in rows:
        axis = int(row[0].split()[0])
        for cell, gain in zip(row[1:], gains):
            e = computed[gain][axis]
            kind = cell.split(",")[0].strip("* ")
            assert kind == e["kind"], (axis, gain, cell, e["kind"])
            assert _cell_matches(cell, e["surface_eigenvalues"]), (axis, gain, cell, e)


def test_negative_control_a_wrong_printed_eigenvalue_is_caught():
    assert not _cell_matches("attracting, `-0.006 +- 0.3i`", [[-0.005, 0.29997], [-0.005, -0.3]])
    assert _cell_matches("attracting, `-0.005 +- 0.3i`", [[-0.005, 0.29997], [-0.005, -0.3]])


def test_rigid_body_reproduction_predictions_and_axes():
    # the "predicted" column and the axis follow from energy conservation alone:
    # |L_final| = sqrt(2 I_axis H0) on the axis the paper states
    from metriplectic.reproduce import PAPER_AXIS

    inertia = np.array([10.0, 5.0, 1.0])
    rows = _table(DOCS / "rigid-body.md", "| 2kC' | L(0) |")
    assert len(rows) == 6
    for gain_s, L0_s, axis_s, *_, final_s, predicted_s in rows:
        gain = float(gain_s)
        L0 = np.array([float(v) for v in L0_s.strip("()").split(",")])
        axis = int(axis_s)
        assert axis == PAPER_AXIS[gain]
        H0 = 0.5 * np.sum(L0**2 / inertia)
        magnitude = np.sqrt(2 * inertia[axis - 1] * H0)
        predicted = [float(v) for v in predicted_s.strip("()").split(",")]
        final = [float(v) for v in final_s.strip("()").split(",")]
        printed = predicted_s.strip("()").split(",")[axis - 1].strip()
        assert _agrees(printed.lstrip("-"), magnitude)
        assert [abs(p) > 0 for p in predicted] == [i == axis - 1 for i in range(3)]
        assert np.sign(final[axis - 1]) == np.sign(predicted[axis - 1])


@pytest.mark.parametrize("printed, value, ok", [("0.3", 0.29997, True), ("0.3", 0.3502, False),
                                                ("1.058300524", 1.0583005244, True)])
def test_rounding_rule(printed, value, ok):
    assert _agrees(printed, value) is ok
