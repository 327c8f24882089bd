"""The PIC plasma as a MetriplecticSystem: the structure check runs on it and reports, rather
than hides, that the entropy is not a Casimir of the particle bracket."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import metriplectic as m
from metriplectic.vlasov import collisions as col
from metriplectic.vlasov import pic
from metriplectic.vlasov.loading import load_landau
from metriplectic.vlasov.system import structure_report, vlasov_system


@pytest.fixture(scope="module")
def plasma():
    x, v, w = load_landau(32, 0.5, 0.1)
    return vlasov_system(w, 4 * np.pi, 4, 0.1, 0.6, vmax=4.0, h_coarse=0.0), {"x": x, "v": v}, w


def test_structure_check_reports_the_missing_casimir(plasma):
    s, z, w = plasma
    rep = m.check_structure(s, around=z, n_samples=2, n_probes=4)
    assert rep.failed() == ["S Casimir"], rep.format_table()
    assert rep["S Casimir"].residual > 0.1  # order one, not round-off
    diag = structure_report(s, z)
    assert diag["J_grad_S"] > 0.1 * diag["J_grad_H"] and diag["entropy_is_casimir"] is False
    assert diag["G_grad_H"] < 1e-12 * diag["G_grad_S"]
    # J grad S is S_{v_x}/w in the x-slot, computed here independently of the system
    cell = col.cell_index(jnp.asarray(z["x"]), np.pi, 4)
    mesh = col.VelocityMesh.covering(4.0, 0.6)
    import jax

    gS = jax.grad(lambda u: col.entropy(u, jnp.asarray(w), cell, 4, np.pi, mesh))(
        jnp.asarray(z["v"]))
    assert abs(diag["J_grad_S"] - float(jnp.linalg.norm(gS[:, 0] / w))) < 1e-12 * diag["J_grad_S"]


def test_casimir_row_passes_for_a_function_of_v_y_negative_control(plasma):
    """With an entropy of v_y alone (a Casimir of the particle bracket) the same row passes: the
    failure above is the entropy's, not the check's."""
    s, z, _ = plasma
    t = m.MetriplecticSystem(J=s.poisson_op, G=None,
                             H=lambda z, p: 0.5 * jnp.sum(p["w"][:, None] * z["v"] ** 2),
                             S=lambda z, p: -jnp.sum(p["w"] * z["v"][:, 1] ** 4),
                             fields={"x": (32,), "v": (32, 2)}, params=s.params)
    rep = m.check_structure(t, around=z, n_samples=2, n_probes=4)
    assert rep["S Casimir"].passed, rep.format_table()
    # and with the plasma's entropy on that same reduced system the row fails again
    u = m.MetriplecticSystem(J=s.poisson_op, G=None, H=t.energy_fn, S=s.entropy_fn,
                             fields={"x": (32,), "v": (32, 2)}, params=s.params)
    assert not m.check_structure(u, around=z, n_samples=2, n_probes=4)["S Casimir"].passed


def test_hamiltonian_field_is_the_pic_force(plasma):
    """J grad H = (v_x, -dW/dx / w, 0), with dW/dx the exact derivative of the field energy of
    the Gauss field; one energy-conserving step of dt moves x by dt v_x to O(dt^2)."""
    s, z, w = plasma
    f = s.vector_field(s.ravel(z)) - s.zeta * s.apply_G(s.ravel(z), s.grad_S(s.ravel(z)))
    dz = s.unravel(f)
    np.testing.assert_allclose(np.asarray(dz["x"]), z["v"][:, 0], rtol=0, atol=1e-14)
    assert float(jnp.max(jnp.abs(dz["v"][:, 1]))) == 0.0
    grid = pic.Grid(4 * np.pi, 4)
    x1, v1, *_ = pic.hamiltonian_step(jnp.asarray(z["x"]), jnp.asarray(z["v"]),
                                      pic.gauss_field(jnp.asarray(z["x"]), jnp.asarray(w), grid),
                                      jnp.asarray(w), 1e-3, grid, 4)
    acc = (np.asarray(v1[:, 0]) - z["v"][:, 0]) / 1e-3
    np.testing.assert_allclose(acc, np.asarray(dz["v"][:, 0]), rtol=0,
                               atol=1e-2 * np.max(np.abs(acc)))


def test_the_run_system_in_ampere_form_is_the_flow_the_pic_push_discretises():
    """The system the run integrates (the field in the state): J antisymmetric on random
    vectors, G grad H = 0 (the collisions keep the energy), and J grad H the limit of the PIC
    push, (Phi_dt(z) - z)/dt -> J grad H at first order (its error halves with dt); a sign
    error in J's field coupling (negative control) keeps J antisymmetric but breaks the
    limit."""
    import jax

    from metriplectic.vlasov.simulation import RECORD, _flows, run_system

    x, v, w = load_landau(64, 0.5, 0.2)
    grid = pic.Grid(4 * np.pi, 8)
    mesh = col.entropy_mesh(4.0, 0.6, 0.0)
    s = run_system(w, grid, 0.1, mesh)
    E = pic.gauss_field(jnp.asarray(x), jnp.asarray(w), grid)
    z = s.ravel({"x": jnp.asarray(x), "v": jnp.asarray(v), "E": E,
                 "record": jnp.zeros(len(RECORD))})
    rng = np.random.default_rng(0)
    a, b = (jnp.asarray(rng.normal(size=s.dim)) for _ in range(2))
    Ja, Jb = s.apply_J(z, a), s.apply_J(z, b)
    assert abs(float(a @ Jb + b @ Ja)) < 1e-12 * float(jnp.abs(a) @ jnp.abs(Jb))
    gH = s.grad_H(z)
    GgH = s.apply_G(z, gH)
    assert float(jnp.max(jnp.abs(GgH))) < 1e-12 * float(jnp.max(jnp.abs(s.apply_G(z, a))))
    push = jax.jit(_flows(grid, 0.1, mesh, pic.segments_needed(5.0, 0.2, grid), 60, 1,
                          "maxwell", None)[0])
    f = s.unravel(s.apply_J(z, gH))
    z0 = s.unravel(z)
    errs, d = [], {}
    for dt in (0.02, 0.01):
        z1 = s.unravel(push(s, z, jnp.asarray(dt))[0])
        d = {k: (np.asarray(z1[k]) - np.asarray(z0[k])) / dt for k in ("x", "v", "E")}
        d["x"] = (np.mod(d["x"] * dt + 2 * np.pi, 4 * np.pi) - 2 * np.pi) / dt  # periodic x
        errs.append(max(np.abs(d[k] - np.asarray(f[k])).max() / np.abs(np.asarray(f[k])).max()
                        for k in d))
    assert errs[1] < 0.6 * errs[0] and errs[1] < 0.05, errs
    # negative control: the field's pull on the particles (all of dv_x/dt) with the wrong sign
    bad = -np.asarray(f["v"])[:, 0]
    assert np.abs(d["v"][:, 0] - bad).max() > 10 * errs[1] * np.abs(bad).max()
