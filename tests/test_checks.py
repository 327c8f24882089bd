"""Tests of :mod:`metriplectic.checks` and ``metriplectic check``.

Positive controls (the seed paper's rigid body, an se(3) Lie-Poisson system) must pass every
axiom. Each negative control breaks one axiom on purpose; the test states which rows must fail
(``MUST_FAIL``), which must pass because they survive the defect logically (``MUST_PASS``), and
leaves unasserted only a row whose outcome depends on the samples (named in a comment).
"""

from __future__ import annotations

import argparse
import json
import math
import textwrap
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from metriplectic import (
    MetriplecticSystem,
    lie_poisson,
    metric_from_energy,
    se3_structure_constants,
    so3_structure_constants,
)
from metriplectic.checks import AXIOMS, CheckRow, StructureReport, check_structure
from metriplectic.cli import check as check_cli

INERTIA = (10.0, 5.0, 1.0)  # seed paper, figures 1-12
K = 0.1  # 2 k C'(L^2) = 0.1 with C(L^2) = L^2 / 2
L0 = (1.0, 0.1, 0.1)  # seed paper, figure 1
J_SO3 = lie_poisson(so3_structure_constants())


def energy(inertia: tuple[float, ...] = INERTIA, scale: float = 1.0):
    I = jnp.asarray(inertia)

    def H(z, params):
        return scale * 0.5 * jnp.sum(z**2 / I)

    return H


def casimir(z, params):
    return 0.5 * jnp.dot(z, z)


def rigid_body(**overrides) -> MetriplecticSystem:
    """The seed paper's metriplectic servo-motor; ``overrides`` replace J, G, H or S."""
    H = energy()
    parts = dict(J=J_SO3, G=metric_from_energy(H, K), H=H, S=casimir)
    parts.update(overrides)
    return MetriplecticSystem(names=("L1", "L2", "L3"), zeta=1.0, name="rigid body", **parts)


def conformal_poisson(z, params):
    """(1 + L1^2) J_so3: nonlinear, yet Poisson, since in three dimensions J_ij = eps_ijk v_k is
    Poisson iff v . curl v = 0, which survives v -> f v. Exercises the derivative terms."""
    return (1.0 + z[0] ** 2) * J_SO3(z, params)


# ---------------------------------------------------------------------------- negative controls


def flipped_metric(z, params):
    return -metric_from_energy(energy(), K)(z, params)


def indefinite_metric(z, params):
    """P D P with P the projector orthogonal to grad H and D = diag(1, -1, 1): symmetric,
    G grad H = 0, but with eigenvalues of both signs."""
    g = jax.grad(energy())(z, params)
    P = jnp.eye(3) - jnp.outer(g, g) / jnp.dot(g, g)
    return K * jnp.dot(g, g) * (P @ jnp.diag(jnp.array([1.0, -1.0, 1.0])) @ P)


def first_component(z, params):
    return z[0]


def random_jacobi_breaker(seed: int = 0) -> MetriplecticSystem:
    """Random antisymmetric structure constants in dimension 5 (seeded).

    ``c[i, j, k]`` is random for ``i, j < 4``; index 4 is central (``c[4, :, :] = c[:, 4, :] =
    0``), so ``J[:, 4] = 0`` and ``S = z_4^2 / 2`` is an exact Casimir. Only Jacobi can fail.
    """
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((4, 4, 5))
    c = np.zeros((5, 5, 5))
    c[:4, :4, :] = a - a.transpose(1, 0, 2)
    H = energy((1.0, 2.0, 3.0, 4.0, 5.0))
    return MetriplecticSystem(
        J=lie_poisson(c),
        G=metric_from_energy(H, K),
        H=H,
        S=lambda z, params: 0.5 * z[4] ** 2,
        names=("a", "b", "c", "d", "e"),
        name="random Lie-Poisson",
    )


def se3_system(structure_constants=None) -> MetriplecticSystem:
    """Underwater-vehicle-like se(3) Lie-Poisson system with S = |P|^2 / 2 (a Casimir)."""
    c = se3_structure_constants() if structure_constants is None else structure_constants
    H = energy((3.0, 2.0, 1.0, 1.5, 2.5, 0.5))
    return MetriplecticSystem(
        J=lie_poisson(c),
        G=metric_from_energy(H, K),
        H=H,
        S=lambda z, params: 0.5 * jnp.dot(z[3:], z[3:]),
        names=("L1", "L2", "L3", "P1", "P2", "P3"),
        name="se(3)",
    )


#: name -> (system, rows that must fail, rows that may go either way at given samples)
CONTROLS: dict[str, tuple[MetriplecticSystem, set[str], set[str]]] = {
    # sign flip: zeta G <= 0, so S decreases; symmetry and G grad H = 0 survive
    "sign-flipped G": (rigid_body(G=flipped_metric), {"G semi-definite", "dS/dt >= 0"}, set()),
    # G from H with the inertias reversed: symmetric and semi-definite, but G grad H != 0
    "G from wrong H": (
        rigid_body(G=metric_from_energy(energy((1.0, 5.0, 10.0)), K)),
        {"H null for G", "dH/dt = 0"},
        set(),
    ),
    # indefinite G: dS/dt = (PL).D(PL) has either sign depending on the state
    "indefinite G": (rigid_body(G=indefinite_metric), {"G semi-definite"}, {"dS/dt >= 0"}),
    # S = L1 is no Casimir; dS/dt = (L x omega)_1 + (G e1)_1 has either sign
    "S = L1 (no Casimir)": (rigid_body(S=first_component), {"S Casimir"}, {"dS/dt >= 0"}),
    "J breaks Jacobi (dim 5)": (random_jacobi_breaker(), {"Jacobi identity"}, set()),
}


def _around(system: MetriplecticSystem) -> np.ndarray:
    return np.asarray(L0) if system.dim == 3 else np.ones(system.dim)


def test_rigid_body_passes_every_axiom():
    report = check_structure(rigid_body(), around=L0, n_samples=16, radius=0.5)
    assert isinstance(report, StructureReport)
    assert report.passed, report.format_table()
    assert report.failed() == []
    assert [row.axiom for row in report.rows] == list(AXIOMS)
    for row in report.rows:
        if row.bound == "upper":
            assert 0.0 <= row.residual < 1e-14, row
        else:
            assert row.residual > -1e-14, row
    # the servo-motor produces entropy away from the principal axes
    assert report["dS/dt >= 0"].residual > 0


def test_nonlinear_poisson_tensor_passes_jacobi_at_rounding_level():
    report = check_structure(rigid_body(J=conformal_poisson), around=L0, n_samples=16, radius=0.5)
    assert report.passed, report.format_table()
    assert 0 < report["Jacobi identity"].residual < 1e-14  # not trivially zero


def test_se3_lie_poisson_passes_jacobi_and_everything_else():
    report = check_structure(se3_system(), around=np.linspace(0.5, 1.5, 6), radius=0.5)
    assert report.passed, report.format_table()
    assert report["Jacobi identity"].residual < 1e-14


def test_perturbed_se3_fails_jacobi_in_proportion_to_the_perturbation():
    rng = np.random.default_rng(1)
    a = rng.standard_normal((6, 6, 6))
    noise = a - a.transpose(1, 0, 2)
    residuals = []
    for eps in (1e-6, 1e-3):
        report = check_structure(
            se3_system(se3_structure_constants() + eps * noise), around=np.ones(6), radius=0.5
        )
        assert "Jacobi identity" in report.failed()
        assert report["J antisymmetric"].passed
        residuals.append(report["Jacobi identity"].residual)
    assert 1e-7 < residuals[0] < 1e-4
    assert 100 < residuals[1] / residuals[0] < 10000


@pytest.mark.parametrize("label", list(CONTROLS))
def test_negative_control_fails_exactly_the_broken_axiom(label):
    system, must_fail, undetermined = CONTROLS[label]
    report = check_structure(system, around=_around(system), n_samples=16, radius=0.5)
    must_pass = set(AXIOMS) - must_fail - undetermined
    failed = set(report.failed())
    assert must_fail <= failed, report.format_table()
    assert not (must_pass & failed), report.format_table()
    assert not report.passed
    for axiom in must_fail:  # failures are of order one, not marginal
        assert abs(report[axiom].residual) > 1e-3, report[axiom]


def test_undetermined_rows_do_fail_at_some_states():
    """dS/dt >= 0 does catch the indefinite G and the non-Casimir S at suitable states."""
    indefinite = CONTROLS["indefinite G"][0]
    # the ones state plus standard-normal draws reaches states where (PL).D(PL) < 0
    wide = check_structure(indefinite, around=np.ones(3), radius=1.0, n_samples=16)
    assert set(wide.failed()) == {"G semi-definite", "dS/dt >= 0"}
    no_casimir = CONTROLS["S = L1 (no Casimir)"][0]
    wide = check_structure(no_casimir, around=np.ones(3), radius=1.0, n_samples=16)
    assert set(wide.failed()) == {"S Casimir", "dS/dt >= 0"}


def test_residuals_are_scale_invariant():
    """z -> 1e3 z and H -> 1e-4 H leave the good systems' residuals at rounding level."""
    H = energy(scale=1e-4)
    for J in (J_SO3, conformal_poisson):
        scaled = MetriplecticSystem(
            J=J, G=metric_from_energy(H, K), H=H, S=casimir, names=("L1", "L2", "L3")
        )
        report = check_structure(scaled, around=1e3 * np.asarray(L0), n_samples=16, radius=0.5)
        assert report.passed, report.format_table()
        for row in report.rows:
            if row.bound == "upper":
                assert row.residual < 1e-14, row
            else:
                assert row.residual > -1e-14, row
    # a broken system: its structural residuals are the same number at both scales
    base = CONTROLS["G from wrong H"][0]
    states = check_structure(base, around=L0, n_samples=8, radius=0.5).states
    r1 = check_structure(base, states)
    r2 = check_structure(base, 1e3 * states)
    for axiom in AXIOMS[:6]:
        # the semi-definite row sits at its rounding floor here; the equilibration (D^-1/2 G
        # D^-1/2, docs/checks.md) lifts that floor by the ratio of the row norms (~70 here)
        floor = 1e-14 if axiom == "G semi-definite" else 1e-15
        assert math.isclose(r1[axiom].residual, r2[axiom].residual, rel_tol=1e-9, abs_tol=floor)
    assert r2["H null for G"].residual > 0.1


def test_zero_metric_and_constant_entropy_give_zero_not_nan():
    zero = MetriplecticSystem(
        J=J_SO3,
        G=lambda z, p: jnp.zeros((3, 3)),
        H=energy(),
        S=lambda z, p: jnp.asarray(0.0),
        names=("L1", "L2", "L3"),
    )
    report = check_structure(zero, around=L0)
    assert report.passed, report.format_table()
    assert report["G semi-definite"].residual == 0.0
    assert report["dS/dt >= 0"].residual == 0.0
    # at the origin everything vanishes, still no NaN
    at_origin = check_structure(rigid_body(), np.zeros((1, 3)))
    assert at_origin.passed
    assert all(row.residual == 0.0 for row in at_origin.rows)


def test_nan_fails_and_serialises_as_null():
    def bad_energy(z, params):
        return 0.5 * jnp.sum(z**2 / jnp.asarray(INERTIA)) + jnp.sqrt(z[0] - 1.0)  # NaN if z0 < 1

    report = check_structure(rigid_body(H=bad_energy), np.array([[2.0, 0.1, 0.1], [0.5, 0, 0]]))
    assert not report.passed
    assert "dH/dt = 0" in report.failed()
    assert report["dH/dt = 0"].worst_sample == 1
    text = json.dumps(report.to_dict(), allow_nan=False)
    assert '"residual": null' in text


def test_sampling_is_deterministic_and_validated():
    system = rigid_body()
    a = check_structure(system, around=L0, n_samples=5, seed=3)
    b = check_structure(system, around=L0, n_samples=5, seed=3)
    c = check_structure(system, around=L0, n_samples=5, seed=4)
    assert a.states.shape == (5, 3)
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.states[0], L0)  # the centre is the first sample
    assert not np.array_equal(a.states[1:], c.states[1:])
    assert check_structure(system, np.array(L0)).states.shape == (1, 3)
    assert check_structure(system).states.shape == (8, 3)  # default: around ones
    with pytest.raises(ValueError, match="states, around"):
        check_structure(system, np.ones((2, 3)), around=L0)
    with pytest.raises(ValueError, match="states"):
        check_structure(system, np.ones((2, 4)))
    with pytest.raises(ValueError, match="around"):
        check_structure(system, around=[1.0, np.inf, 0.0])
    with pytest.raises(ValueError, match="n_samples"):
        check_structure(system, around=L0, n_samples=0)
    with pytest.raises(ValueError, match="rtol"):
        check_structure(system, around=L0, rtol=-1.0)
    with pytest.raises(TypeError, match="system"):
        check_structure("not a system")  # type: ignore[arg-type]


def test_report_formats():
    report = check_structure(CONTROLS["sign-flipped G"][0], around=L0)
    table = report.format_table()
    lines = table.splitlines()
    assert len(lines) == 3 + len(AXIOMS) + 1
    assert "FAIL" in table and "G semi-definite" in table
    assert lines[-1].startswith("2 of 8 axioms fail")
    d = report.to_dict()
    assert d["passed"] is False
    assert d["failed"] == ["G semi-definite", "dS/dt >= 0"]
    assert [c["axiom"] for c in d["checks"]] == list(AXIOMS)
    json.dumps(d, allow_nan=False)


# ---------------------------------------------------------------------------- command line

#: A sibling module imported by the system file. Python caches it in sys.modules, so every
#: command below checks the same system objects and reuses one compilation per sample count.
SIBLING_FILE = textwrap.dedent(
    """
    import jax.numpy as jnp
    from metriplectic import (MetriplecticSystem, lie_poisson, metric_from_energy,
                              so3_structure_constants)

    I = jnp.array([10.0, 5.0, 1.0])

    def H(z, params):
        return 0.5 * jnp.sum(z**2 / I)

    def S(z, params):
        return 0.5 * jnp.dot(z, z)

    J = lie_poisson(so3_structure_constants())
    rigid_body = MetriplecticSystem(J=J, G=metric_from_energy(H, 0.1), H=H, S=S,
                                    names=("L1", "L2", "L3"), name="rigid body")
    broken = MetriplecticSystem(J=J, G=lambda z, p: -metric_from_energy(H, 0.1)(z, p), H=H,
                                S=S, names=("L1", "L2", "L3"), name="sign-flipped")
    """
)

SYSTEM_FILE = textwrap.dedent(
    """
    import jax.numpy as jnp
    from _check_cli_fixture import broken, rigid_body

    def with_state():
        return rigid_body, jnp.array([1.0, 0.1, 0.1])

    def make():
        return rigid_body

    def needs_argument(x):
        return rigid_body

    def returns_junk():
        return 42

    def bad_z0():
        return rigid_body, [1.0, 2.0]

    not_a_system = 3
    """
)


@pytest.fixture(scope="module")
def system_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("cli")
    (folder / "_check_cli_fixture.py").write_text(SIBLING_FILE)
    path = folder / "systems.py"
    path.write_text(SYSTEM_FILE)
    return path


def cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="metriplectic")
    check_cli.add_parser(parser.add_subparsers())
    args = parser.parse_args(argv)
    return args.func(args)


def test_cli_rigid_body_exits_0(system_file, capsys):
    assert cli(["check", f"{system_file}:rigid_body"]) == 0
    out = capsys.readouterr().out
    assert "all axioms pass" in out and "Jacobi identity" in out
    for name in ("make", "with_state"):
        assert cli(["check", f"{system_file}:{name}"]) == 0
    assert capsys.readouterr().err == ""


def test_cli_failing_system_exits_1(system_file, capsys):
    assert cli(["check", f"{system_file}:broken"]) == 1
    out = capsys.readouterr().out
    assert "FAIL" in out and "G semi-definite" in out


def test_cli_json_and_sampling_options(system_file, capsys):
    argv = ["check", f"{system_file}:rigid_body", "--json", "--samples", "4", "--seed", "7"]
    assert cli([*argv, "--around", "1", "0.1", "0.1"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["passed"] is True and d["n_samples"] == 4
    assert d["states"][0] == [1.0, 0.1, 0.1]
    assert cli([*argv, "--around", "-1e3", "2", "-.5", "--rtol", "1e-12"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["states"][0] == [-1000.0, 2.0, -0.5] and d["rtol"] == 1e-12
    assert cli([*argv, "--around=-1e3,2,3"]) == 0
    assert json.loads(capsys.readouterr().out)["states"][0] == [-1000.0, 2.0, 3.0]
    # a (system, z0) function samples around z0 by default
    assert cli(["check", f"{system_file}:with_state", "--json", "--samples", "4"]) == 0
    assert json.loads(capsys.readouterr().out)["states"][0] == [1.0, 0.1, 0.1]
    # no state at all: the ones state plus standard-normal draws
    assert cli(["check", f"{system_file}:rigid_body", "--json", "--samples", "4"]) == 0
    assert json.loads(capsys.readouterr().out)["states"][0] == [1.0, 1.0, 1.0]


@pytest.mark.parametrize(
    ("target", "extra", "expected"),
    [
        ("{file}", [], "FILE.py:NAME"),
        ("{dir}/missing.py:rigid_body", [], "no such file"),
        ("{file}:nowhere", [], "valid:"),
        ("{file}:not_a_system", [], "must be"),
        ("{file}:needs_argument", [], "no arguments"),
        ("{file}:returns_junk", [], "must return"),
        ("{file}:bad_z0", [], "z0"),
        ("{file}:rigid_body", ["--around", "1", "2"], "--around: expected 3 numbers"),
        ("{file}:rigid_body", ["--around", "1", "2", "x"], "--around"),
        ("{file}:rigid_body", ["--around", "1", "nan", "2"], "finite"),
        ("{file}:rigid_body", ["--samples", "0"], "--samples"),
        ("{file}:rigid_body", ["--seed", "-1"], "--seed"),
        ("{file}:rigid_body", ["--rtol", "inf"], "--rtol"),
        ("{file}:rigid_body", ["--radius", "-0.5"], "--radius"),
    ],
)
def test_cli_bad_arguments_exit_2_with_one_line(system_file, capsys, target, extra, expected):
    target = target.format(file=system_file, dir=system_file.parent)
    assert cli(["check", target, *extra]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("metriplectic check: error: ")
    assert expected in lines[0]
    assert "Traceback" not in captured.err


def test_cli_file_that_fails_to_import(tmp_path, capsys):
    path = tmp_path / "broken.py"
    path.write_text("raise RuntimeError('boom\\nsecond line')\n")
    assert cli(["check", f"{path}:x"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "RuntimeError: boom second line" in err


def test_cli_through_main(system_file, capsys):
    cli_main = pytest.importorskip("metriplectic.cli").main
    assert cli_main(["check", f"{system_file}:rigid_body"]) == 0
    assert cli_main(["check", f"{system_file}:broken"]) == 1
    assert cli_main(["check", f"{system_file}:nowhere"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("metriplectic check: error: NAME")


# ---------------------------------------------------------------------------- docs/checks.md


def residual_table() -> str:
    """The markdown table of docs/checks.md: every control at the samples the tests use."""
    systems = {
        "rigid body (seed paper)": rigid_body(),
        "rigid body, J = (1 + L1^2) J_so3": rigid_body(J=conformal_poisson),
        "se(3) Lie-Poisson": se3_system(),
    }
    systems.update({label: system for label, (system, _, _) in CONTROLS.items()})
    header = "| system | " + " | ".join(AXIOMS) + " | failed |"
    lines = [header, "|" + "---|" * (len(AXIOMS) + 2)]
    for label, system in systems.items():
        report = check_structure(system, around=_around(system), n_samples=16, radius=0.5)
        cells = [
            f"**{row.residual:.1e}**" if not row.passed else f"{row.residual:.1e}"
            for row in report.rows
        ]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {', '.join(report.failed())} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(residual_table())


# ------------------------------------------------------------------- the structure report's text
# A report built from hand-made rows (no system is compiled), its table compared with the layout
# written out by hand: the title, the header, a rule of dashes exactly as long as the longest
# line, one line per axiom and the verdict.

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
