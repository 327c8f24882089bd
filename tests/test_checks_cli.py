"""`metriplectic check --probe/--dense` and the shared FILE.py:NAME loader (check, simulate)."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

from metriplectic.cli import main

ROOT = Path(__file__).resolve().parents[1]

USER_FILE = textwrap.dedent(
    """
    import jax.numpy as jnp
    import metriplectic as mp

    I = jnp.array([10.0, 5.0, 1.0])

    def H(z, p):
        return 0.5 * jnp.sum(z**2 / I)

    J = mp.lie_poisson(mp.so3_structure_constants())
    G = mp.metric_from_energy(H, 0.1)

    def free():
        # the same servo-motor given by products only: no dense form
        system = mp.MetriplecticSystem(J=mp.Operator(J.mv), G=mp.Operator(G.mv), H=H,
                                       S=lambda z, p: 0.5 * z @ z, shape=(3,), name="free")
        return system, jnp.array([1.0, 0.1, 0.1])
    """
)


@pytest.fixture(scope="module")
def user_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("user") / "servo_free.py"
    path.write_text(USER_FILE)
    return path


def test_matrix_free_file_is_checked_by_probes_and_refuses_dense(user_file, capsys):
    assert main(["check", f"{user_file}:free", "--json", "--samples", "3"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["method"] == "probe" and d["n_probes"] == 8 and d["dim"] == 3
    assert d["states"][0] == [1.0, 0.1, 0.1]  # sampled around the returned state
    assert main(["check", f"{user_file}:free", "--dense"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--dense: this system is matrix-free" in err[0]
    assert main(["check", f"{user_file}:free", "--n-probes", "1"]) == 2
    assert "--n-probes" in capsys.readouterr().err


def test_probe_flag_on_a_dense_system_reports_the_probe_path(capsys):
    path = str(ROOT / "examples" / "servo_motor.py")
    assert main(["check", path + ":make", "--probe", "--json", "--samples", "3",
                 "--n-probes", "4"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert (d["method"], d["n_probes"], d["passed"]) == ("probe", 4, True)
    assert main(["check", path + ":make", "--dense", "--samples", "3"]) == 0
    assert "(dense)" in capsys.readouterr().out.splitlines()[0]


def test_simulate_a_user_file(user_file, capsys):
    assert main(["simulate", f"{user_file}:free", "--t-end", "2", "--n-save", "4",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    z = np.asarray(out["state"])
    assert z.shape == (5, 3) and np.allclose(z[0], [1.0, 0.1, 0.1])
    assert abs(out["energy"][-1] - out["energy"][0]) < 1e-10 * out["energy"][0]
    assert out["entropy"][-1] > out["entropy"][0]
    assert main(["simulate", f"{user_file}:free"]) == 2  # no --t-end for a user's system
    assert "--t-end" in capsys.readouterr().err
    assert main(["simulate", f"{user_file}:nowhere", "--t-end", "1"]) == 2
    assert "valid:" in capsys.readouterr().err
