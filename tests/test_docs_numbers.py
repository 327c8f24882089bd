"""Numbers printed in docs/ agree with what they must be (so the docs cannot go stale).

A test here parses a table of a docs page and checks its entries against a law they obey,
comparing to the number of digits printed. Tables recomputed whole are marked tables of
docs/tables.py, compared by tests/test_docs_tables.py (the rigid body's equilibria among them).
"""

from __future__ import annotations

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
