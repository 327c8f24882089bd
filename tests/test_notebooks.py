"""The tutorial notebooks of docs/notebooks/ run from top to bottom and print what they claim.

Each notebook is executed in a fresh kernel (nbclient) and its printed key numbers are read back
and held to the physics: the energy conserved to a few units of eps, the entropy never falling,
and each area's closed form (the servo-motor's final axis, the Taylor-Green entropy, the BKW
fourth moment, the Lorenz exponents summing to the divergence, the van der Pol
Floquet multipliers, a learned model's degeneracies).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = Path(__file__).resolve().parent.parent / "docs" / "notebooks"


def _run(name: str) -> str:
    nb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(NOTEBOOKS)}}).execute()
    text = []
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            if out.get("output_type") == "stream":
                text.append(out["text"])
    return "".join(text)


def _number(label: str, text: str) -> float:
    match = re.search(re.escape(label) + r"\s*([-+0-9.eE]+)", text)
    assert match, f"{label!r} not printed; output:\n{text}"
    return float(match.group(1))


def _common(text: str, eps_max: float = 100.0) -> None:
    assert "entropy never falls: True" in text, text
    assert _number("energy error (eps):", text) < eps_max


def test_servo_motor_notebook():
    text = _run("servo-motor")
    _common(text)
    # g > 0: the largest-inertia axis at constant energy, |L| = sqrt(2 I_max H0)
    assert abs(_number("|L_final| / sqrt(2 I_max H0) =", text) - 1) < 1e-4


def test_kinetic_notebook():
    text = _run("kinetic")
    _common(text)
    # BKW: the fourth moment 8K(2 - K) of the exact solution, to the accuracy of an 8 x 8 grid
    # of particles (6.3 % measured at t = 1; docs/landau.md has its convergence in n)
    assert _number("fourth moment relative error:", text) < 0.1


def test_fluids_notebook():
    text = _run("fluids")
    # dopri8 at rtol 1e-13: H to its local tolerance accumulated over its 8 steps (2.3e-12
    # relative, 1.05e4 eps), not to round-off: dH/dt of the fused field is 1e-17 at the state
    _common(text, eps_max=3e4)
    # Taylor-Green: S(t) = C log(1 + (E_K(0) - E_K(t))/C), E_K = e^{-4 nu t}/4
    assert _number("max |S - S_exact|:", text) < 1e-9


def test_attractors_notebook():
    text = _run("attractors")
    assert "structure checks pass: True" in text, text
    # Lorenz: the divergence is the constant -(sigma + 1 + beta), so the exponents sum to it at
    # any T; lambda_1 = 0.9056 (Viswanath 1998) within 4 of its block error bars at T = 100
    assert _number("|sum - divergence|:", text) < 1e-6
    lam1, err = _number("lambda_1:", text), _number("lambda_1 error bar:", text)
    assert 0 < err < 0.1 and abs(lam1 - 0.9056) < 4 * err + 0.01
    # van der Pol (mu = 1): period 6.6632868593 (SciPy reference of tests/test_attractors.py);
    # Floquet multipliers 1 and exp(loop integral of mu (1 - x^2)) (Liouville)
    assert abs(_number("period:", text) - 6.663286859323) < 1e-8
    assert _number("|trivial multiplier - 1|:", text) < 1e-8
    other = _number("other multiplier:", text)
    assert 0 < other < 1
    assert abs(other / _number("exp(loop integral of div):", text) - 1) < 1e-7


def test_learning_notebook():
    text = _run("learning")
    # the structure holds for any weights: degeneracies and skewness at round-off, G PSD
    assert _number("J grad S residual:", text) < 1e-12
    assert _number("G grad H residual:", text) < 1e-12
    assert _number("max |J + J^T|:", text) < 1e-12
    assert _number("min eigenvalue of G:", text) > -1e-12
    # the learned H under the discrete gradient: exact to round-off, S never falling
    assert _number("relative H drift:", text) < 1e-10
    assert "entropy never falls: True" in text, text
