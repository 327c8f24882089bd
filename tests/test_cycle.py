r"""The cycle (16)-(19) of the Euler-angle servo-motor and its exponents (seed paper eq. 22).

Physics checked here: the cycle is an exact solution of the full system with the servo on; the
linearisation is autonomous (chi2 cyclic); four exponents are neutral (phase and spin rate, a
Jordan block at 0; the spin-axis direction, +-i Omega); the two deciding ones are the L-space
eigenvalues at L = I2 Omega e2 and the roots of their characteristic polynomial; attraction
needs I2 extreme *and* the matching sign of the gain; the printed eq. (22) differs from the
Jacobian and predicts the wrong stability; a trajectory converges onto the family at the
predicted rate; the command line.
"""

from __future__ import annotations

import json
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from metriplectic import cli, cycle
from metriplectic.zoo import rigid_body_euler as rbe

_field = eqx.filter_jit(lambda system, z: system.vector_field(z))

CASES = [
    # (inertia, gain, attracting, kind)
    ((5.0, 10.0, 1.0), 0.1, True, "attracting"),
    ((5.0, 10.0, 1.0), -0.1, False, "repelling"),
    ((10.0, 1.0, 5.0), 0.1, False, "repelling"),
    ((10.0, 1.0, 5.0), -0.1, True, "attracting"),
    ((10.0, 5.0, 1.0), 0.1, False, "saddle"),
    ((10.0, 5.0, 1.0), -0.1, False, "saddle"),
]


@pytest.mark.parametrize("omega", [1.0, -0.7, 2.5])
def test_cycle_is_an_exact_solution_with_the_servo_on(omega):
    for inertia, gain, *_ in CASES[::2]:
        system = rbe.rigid_body_euler(inertia, gain)
        for chi2 in (0.0, 1.3):
            z = cycle.cycle_state(inertia, omega, chi2)
            assert z[4] == inertia[1] * omega
            f = np.asarray(_field(system, jnp.asarray(z)))
            np.testing.assert_allclose(f, [0, omega, 0, 0, 0, 0], rtol=0, atol=1e-14 * (
                1 + abs(omega) * max(inertia)))
            assert np.max(np.abs(np.asarray(rbe.servo_delta_p(system, z)))) < 1e-14


def test_cycle_integrated_stays_on_the_curve_18():
    inertia, omega = (5.0, 10.0, 1.0), 1.0
    system = rbe.rigid_body_euler(inertia, 0.1)
    z0 = cycle.cycle_state(inertia, omega, 0.2)
    traj = rbe.integrate_euler(system, z0, 60.0, n_save=600)
    expected = np.column_stack([np.full_like(traj.t, math.pi / 2), 0.2 + omega * traj.t,
                                0 * traj.t, 0 * traj.t, np.full_like(traj.t, 10.0), 0 * traj.t])
    assert float(np.max(np.abs(traj.z - expected))) < 1e-9


def test_linearisation_is_autonomous_and_block_structured():
    system = rbe.rigid_body_euler((5.0, 10.0, 1.0), 0.1)
    jac = jax.jit(lambda x: jax.jacfwd(system.vector_field)(x))
    J0 = np.asarray(jac(jnp.asarray(cycle.cycle_state((5.0, 10.0, 1.0), 1.0, 0.0))))
    J1 = np.asarray(jac(jnp.asarray(cycle.cycle_state((5.0, 10.0, 1.0), 1.0, 2.1))))
    np.testing.assert_allclose(J0, J1, atol=1e-15)
    assert np.all(J0[:, 1] == 0)  # chi2 is cyclic: e_chi2 (the phase) is an exact null vector
    # delta chi2' = delta p2 / I2 and delta p2' = 0, decoupled from the rest (the paper's text)
    assert J0[1, 4] == pytest.approx(1 / 10.0)
    assert np.max(np.abs(J0[4])) < 1e-15
    assert np.max(np.abs(np.delete(J0[:, 4], 1))) < 1e-15
    # the neutral eigenvectors are tangent to the family {L1 = L3 = 0}; for +-i Omega even
    # dL = 0 (a pure change of orientation: the spin axis in space); the deciding ones are not
    w, V = np.linalg.eig(J0)
    dL = np.asarray(jax.jacfwd(rbe.body_momentum)(jnp.asarray(cycle.cycle_state(
        (5.0, 10.0, 1.0), 1.0))))
    for lam, v in zip(w, V.T, strict=True):
        moved = np.abs(dL @ v)
        if abs(lam.real) < 1e-9:
            assert moved[0] < 1e-12 and moved[2] < 1e-12
            if abs(abs(lam.imag) - 1.0) < 1e-9:
                assert moved[1] < 1e-12
        else:
            assert moved[0] + moved[2] > 0.1


@pytest.mark.parametrize("inertia,gain,attracting,kind", CASES)
def test_exponents_neutral_deciding_and_lspace_crosscheck(inertia, gain, attracting, kind):
    omega = 1.0
    a = cycle.analyse_cycle(inertia, gain, omega)
    assert a.cycle_residual < 1e-14
    assert a.n_neutral == 4 and len(a.deciding) == 2
    neutral = a.exponents[a.neutral]
    neutral = neutral[np.argsort(neutral.imag)]
    np.testing.assert_allclose(neutral, [-1j * omega, 0, 0, 1j * omega], atol=1e-7)
    # the deciding pair = the non-zero L-space eigenvalues at L = I2 Omega e2
    assert a.lspace_match < 1e-12
    assert np.min(np.abs(a.lspace_eigenvalues)) < 1e-14  # the L-space neutral one: |L|
    # ... and the roots of lambda^2 - g W^2 (a1 + a3) lambda + W^2 (1 + g^2 W^2) a1 a3 = 0
    I1, I2, I3 = inertia
    a1, a3 = (I1 - I2) / I1, (I3 - I2) / I3
    roots = np.roots([1.0, -gain * omega**2 * (a1 + a3),
                      omega**2 * (1 + gain**2 * omega**2) * a1 * a3])
    by = lambda v: v[np.lexsort((v.imag, v.real))]  # noqa: E731
    np.testing.assert_allclose(by(a.deciding), by(roots.astype(complex)), atol=1e-12)
    assert a.attracting is attracting and a.kind == kind
    # truth: attracting iff I2 extreme and sign(gain) matches (+ for largest, - for smallest)
    expected = (I2 > max(I1, I3) and gain > 0) or (I2 < min(I1, I3) and gain < 0)
    assert a.attracting is expected
    # the Jacobian's (chi1, chi3, p1, p3) block is the re-derived (22), not the printed one
    d = a.to_dict()
    assert d["corrected_eq22_difference"] < 1e-12
    assert d["paper_eq22_difference"] > 0.1


def test_printed_eq22_gets_the_free_top_wrong_and_the_verdicts_wrong():
    # gain 0: rotation about the largest axis is Hamiltonian-stable (exponents on the imaginary
    # axis); the printed (22) has a real pair +-Omega (from two sign errors in its dp1 row)
    ev = np.linalg.eigvals(cycle.paper_eq22_matrix((5.0, 10.0, 1.0), 0.0, 1.0))
    assert np.max(ev.real) == pytest.approx(1.0, abs=1e-9)
    true = np.linalg.eigvals(cycle.corrected_eq22_matrix((5.0, 10.0, 1.0), 0.0, 1.0))
    assert np.max(np.abs(true.real)) < 1e-12
    np.testing.assert_allclose(np.sort(np.abs(true.imag)), [1, 1, 3, 3], atol=1e-12)
    verdicts = {}
    for inertia, gain, *_ in CASES:
        d = cycle.analyse_cycle(inertia, gain, 1.0).to_dict()
        verdicts[(inertia, gain)] = (d["paper_eq22_attracting"], d["paper_claim_attracting"])
    # printed (22) says the truly attracting (5, 10, 1), g > 0 case has a growing mode
    assert verdicts[((5.0, 10.0, 1.0), 0.1)][0] is False
    # the paper's literal criterion (I1 - I2, I1 - I3 of one sign) calls the saddle attracting
    assert verdicts[((10.0, 5.0, 1.0), 0.1)][1] is True
    assert verdicts[((5.0, 10.0, 1.0), 0.1)][1] is False


def test_free_body_cycle_is_a_centre_not_attracting():
    a = cycle.analyse_cycle((4.0, 10.0, 1.0), 0.0, 1.0)
    assert a.kind.startswith("centre") and not a.attracting and a.n_neutral == 4
    np.testing.assert_allclose(np.sort(a.deciding.imag), [-math.sqrt(13.5), math.sqrt(13.5)],
                               atol=1e-12)
    # (5, 10, 1): the nutation frequency is exactly 3 Omega, so its Floquet multiplier is 1 too
    b = cycle.analyse_cycle((5.0, 10.0, 1.0), 0.0, 1.0)
    assert b.kind.startswith("centre") and not b.attracting and b.n_neutral == 6
    assert sum("resonance" in label for label in b.labels) == 2


def test_bad_inputs():
    with pytest.raises(ValueError, match="omega"):
        cycle.analyse_cycle((5.0, 10.0, 1.0), 0.1, 0.0)
    with pytest.raises(ValueError, match="inertia"):
        cycle.analyse_cycle((5.0, -10.0, 1.0), 0.1, 1.0)
    with pytest.raises(ValueError, match="gain"):
        cycle.analyse_cycle((5.0, 10.0, 1.0), float("inf"), 1.0)


def test_distance_to_family():
    assert cycle.distance_to_family([0.0, -3.0, 0.0]) == 0.0
    assert cycle.distance_to_family([1e-12, 1.0, 0.0]) == pytest.approx(1e-12, rel=1e-12)
    assert cycle.distance_to_family([1.0, 1.0, 0.0]) == pytest.approx(math.pi / 4)


def test_convergence_onto_the_family_at_the_deciding_rate(tmp_path):
    data = cycle.cycle_convergence_data(n_save=600)
    t, d = data["t"], data["distance"]
    assert d[0] > 0.3 and np.max(d[t > 45]) < 1e-9
    # energy conserved, entropy non-decreasing along the way
    assert np.max(np.abs(data["energy"] / data["energy"][0] - 1)) < 1e-9
    # (to integration accuracy: rtol 1e-12 of S ~ 61 at the end)
    assert np.min(np.diff(data["entropy"])) > -1e-11 * np.max(np.abs(data["entropy"]))
    # log-distance slope over the linear regime matches Re(lambda) of the deciding pair
    window = (d < 1e-3) & (d > 1e-9)
    slope = np.polyfit(t[window], np.log(d[window]), 1)[0]
    assert slope == pytest.approx(data["rate"], rel=0.05)
    assert data["rate"] == pytest.approx(-0.5 * data["omega"] ** 2, rel=1e-9)  # (5, 10, 1)
    # the cycle reached is a closed orbit on the family
    cp, cc = data["cycle_p"], data["cycle_chi"]
    assert np.max(np.abs(cp[-1] - cp[0])) < 1e-8 and abs(cc[-1, 0] - cc[0, 0]) < 1e-8
    paths = cycle.plot_cycle_convergence(data, tmp_path / "sub" / "cycle")
    assert [p.suffix for p in paths] == [".png", ".svg"]
    assert all(p.stat().st_size > 1000 for p in paths)


# ---------------------------------------------------------------------------- command line


def _run(argv: list[str]) -> int:
    try:
        return cli.main(argv)
    except SystemExit as exc:  # argparse-level errors
        return int(exc.code)


def test_cli_cycle_json(capsys):
    rc = _run(["cycle", "rigid-body", "--inertia", "5", "10", "1", "--gain", "0.1", "--omega",
               "1", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["exponents"]) == 6 and all(len(e) == 2 for e in out["exponents"])
    assert out["neutral"] == 4 and out["attracting"] is True and out["kind"] == "attracting"
    assert np.allclose(sorted(e[0] for e in out["deciding"]), [-0.5, -0.5])
    assert len(out["paper_eq22_exponents"]) == 4
    rc = _run(["cycle", "rigid-body", "--inertia", "10", "5", "1", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["attracting"] is False and out["kind"] == "saddle"


def test_cli_cycle_text_and_table(capsys):
    assert _run(["cycle", "rigid-body", "--inertia", "10", "1", "5", "--gain", "-0.1"]) == 0
    text = capsys.readouterr().out
    assert "verdict: attracting" in text and "spin-axis direction" in text
    assert _run(["cycle", "rigid-body", "--table"]) == 0
    table = capsys.readouterr().out
    assert table.count("\n") == 8 and "saddle" in table
