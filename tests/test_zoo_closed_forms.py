"""Reference systems against the closed forms of their docstrings.

Each test states a formula of a zoo module's docstring at parameter values away from 1, so that
a swapped product and quotient, or a lost factor, changes the number."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from metriplectic.zoo import get_example
from metriplectic.zoo.friction_oscillator import friction_oscillator, mechanical_energy
from metriplectic.zoo.rigid_body_euler import _describe, rigid_body_euler
from metriplectic.zoo.thermoelastic_pendulum import _temperatures, thermoelastic_pendulum


def test_mechanical_energy_is_p2_over_2m_plus_k_q2_over_2():
    system = friction_oscillator(m=2.0, k=3.0)
    z = np.array([[0.5, 1.5, 0.0], [-2.0, 0.25, 7.0]])
    expected = z[:, 1] ** 2 / (2 * 2.0) + 3.0 * z[:, 0] ** 2 / 2
    np.testing.assert_allclose(mechanical_energy(system, z), expected, rtol=1e-15)


@pytest.mark.parametrize("gain, axis", [(0.1, 0), (-0.1, 2)])
def test_rigid_body_equilibrium_is_the_axis_energy_conservation_gives(gain, axis):
    """Servo gain > 0: the axis of largest inertia, < 0: of smallest; |L| = sqrt(2 I_i H0)
    with H0 = sum L_i^2 / 2 I_i, and the sign of L0 along that axis (+ when it is 0)."""
    inertia = np.array([10.0, 5.0, 1.0])
    ex = get_example("rigid-body")
    for L0 in (np.array([-0.3, 1.0, -0.2]), np.array([0.0, 1.0, 0.0])):
        system, z0 = ex.build(inertia=inertia, gain=gain, L0=L0)
        H0 = 0.5 * np.sum(L0**2 / inertia)
        expected = np.zeros(3)
        expected[axis] = (np.sign(L0[axis]) or 1.0) * np.sqrt(2 * inertia[axis] * H0)
        np.testing.assert_allclose(ex.equilibrium(system, z0), expected, rtol=1e-15)


def test_euler_system_names_itself_and_describes_states_in_order():
    assert rigid_body_euler().name == "rigid-body-euler"  # in reports, messages, cache keys
    z = np.array([0.5, 1.0, 2.0, 3.0, 4.0, 5.0])
    assert _describe(z) == ("chi = (0.5, 1, 2), p = (3, 4, 5), "
                            f"sin(chi1) = {np.sin(0.5):.3g}")


def test_thermoelastic_entropies_follow_fouriers_law():
    """S1' = -Q / theta1, S2' = Q / theta2 with Q = kappa (theta1 - theta2) (zeta = 1)."""
    system = thermoelastic_pendulum(kappa=0.7)
    ex = get_example("thermoelastic-pendulum")
    _, z0 = ex.build(kappa=0.7)
    z = jnp.asarray(z0).at[8].add(0.3)  # the springs at different temperatures
    t1, t2 = (float(t) for t in _temperatures(z, system.params))
    assert abs(t1 - t2) > 0.1
    Q = 0.7 * (t1 - t2)
    rate = np.asarray(system.vector_field(z))[8:]
    np.testing.assert_allclose(rate, [-Q / t1, Q / t2], rtol=1e-13)
