"""One stability classifier for equilibria and cycles (metriplectic.stability).

Checked: the kinds on eigenvalues of known sign, the relative tolerance, the rule that a wrong
count of neutral exponents never yields "attracting" or "repelling", and the physics that ties the
two users together: the deciding exponents of the Euler-angle cycle about e2 are the L-space
eigenvalues at L = I2 Omega e2, so the cycle (metriplectic.cycle) and the equilibrium
(metriplectic.equilibria) must get the same verdict from the shared classifier.
"""

from __future__ import annotations

import numpy as np
import pytest

from metriplectic import cycle
from metriplectic.equilibria import rigid_body_equilibria
from metriplectic.stability import FAMILY_KINDS, KINDS, classify, classify_family


@pytest.mark.parametrize("eigenvalues, kind", [
    ([-1.0, -2.0 + 1j, -2.0 - 1j], "attracting"),
    ([1.0, 0.5j + 2.0], "repelling"),
    ([-1.0, 1.0], "saddle"),
    ([1j, -1j], "center"),
    ([0.0, -1.0], "degenerate"),
])
def test_kinds_from_the_signs_of_the_real_parts(eigenvalues, kind):
    assert classify(np.array(eigenvalues), scale=1.0) == kind
    assert kind in KINDS


def test_tolerance_is_relative_to_the_jacobian():
    ev = np.array([-1e-8, -1e-8])
    assert classify(ev, scale=1.0, rtol=1e-9) == "attracting"
    assert classify(ev, scale=1e3, rtol=1e-9) == "center"  # round-off of a larger Jacobian


def test_family_verdicts_need_the_expected_neutral_count():
    for ev, kind in (([-1.0, -2.0], "attracting"), ([1.0, 2.0], "repelling"),
                     ([-1.0, 2.0], "saddle"), ([1j, -1j], "center")):
        assert classify_family(np.array(ev), 1.0, n_neutral=4, expected_neutral=4) == kind
    # negative controls: one neutral exponent too many (or too few) and the verdict is withheld
    assert classify_family(np.array([-1.0]), 1.0, n_neutral=5, expected_neutral=4) == "degenerate"
    assert classify_family(np.array([1.0]), 1.0, n_neutral=5, expected_neutral=4) == "unstable"
    # a zero deciding exponent beside a growing one: unstable, not "repelling"
    assert classify_family(np.array([0.0, 1e-3]), 1.0, n_neutral=4,
                           expected_neutral=4) == "unstable"
    # saddle and center do not depend on the count
    assert classify_family(np.array([-1.0, 1.0]), 1.0, n_neutral=3, expected_neutral=4) == "saddle"
    assert set(FAMILY_KINDS) >= set(KINDS)


@pytest.mark.parametrize("inertia, gain", [
    ((5.0, 10.0, 1.0), 0.1), ((5.0, 10.0, 1.0), -0.1), ((10.0, 1.0, 5.0), 0.1),
    ((10.0, 1.0, 5.0), -0.1), ((10.0, 5.0, 1.0), 0.1),
])
def test_cycle_and_equilibrium_about_e2_get_one_verdict(inertia, gain):
    omega = 1.0
    a = cycle.analyse_cycle(inertia, gain, omega)
    (eq,) = [e for e in rigid_body_equilibria(inertia, gain, L_norm=inertia[1] * omega)
             if e["axis"] == 2 and e["L"][1] > 0]
    assert a.kind == eq["kind"]
    surface = np.array([complex(*v) for v in eq["surface_eigenvalues"]])
    np.testing.assert_allclose(np.sort_complex(a.deciding), np.sort_complex(surface),
                               atol=1e-12)
