"""Bad input names its real cause: output paths, conversions, non-finite parameters."""

from __future__ import annotations

import numpy as np
import pytest

import metriplectic as m
from metriplectic.cli import main
from metriplectic.io import OutputPathError, atomic_write_text, check_output_file


def _one_line_exit_2(args, capsys):
    try:
        code = main(args)
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    return err


@pytest.mark.parametrize("command", [["simulate", "rigid-body", "--t-end", "1"], ["reproduce"]])
def test_empty_out_is_an_error_naming_the_option(command, capsys):
    err = _one_line_exit_2(command + ["--out", ""], capsys)
    assert "--out" in err and "empty" in err


def test_unusable_out_names_the_given_path_not_a_temporary(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    target = blocker / "run.nc"
    err = _one_line_exit_2(["simulate", "rigid-body", "--t-end", "1", "--out", str(target)],
                           capsys)
    assert str(target) in err and ".part" not in err and "write-test" not in err
    err = _one_line_exit_2(["simulate", "rigid-body", "--out", str(tmp_path)], capsys)
    assert "is a directory" in err
    err = _one_line_exit_2(["simulate", "rigid-body", "--out", str(tmp_path / "x.txt")], capsys)
    assert "valid: .nc, .csv" in err
    err = _one_line_exit_2(["reproduce", "--out", str(blocker)], capsys)
    assert "not a directory" in err


def test_atomic_write_failure_names_the_final_file(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OSError) as info:
        atomic_write_text(blocker / "out.txt", "data")
    assert info.value.filename == str(blocker / "out.txt")
    # negative control: a writable place works and leaves no temporary behind
    atomic_write_text(tmp_path / "ok.txt", "data")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "ok.txt"]
    with pytest.raises(OutputPathError, match="--out: expected a file path"):
        check_output_file("  ")


def _H(z, p):
    return 0.5 * z @ z


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"zeta": "abc"}, r"zeta: expected a finite number; got 'abc'"),
        ({"zeta": float("nan")}, r"zeta: expected a finite number"),
        ({"params": {"k": "abc"}}, r"params\['k'\]: expected a number"),
        ({"params": {"k": [1.0, float("nan")]}}, r"params\['k'\]: expected finite values"),
        ({"params": [1.0]}, r"params: expected a dict"),
    ],
)
def test_system_arguments_are_validated_where_they_enter(kwargs, pattern):
    with pytest.raises(ValueError, match=pattern):
        m.MetriplecticSystem(J=None, G=None, H=_H, S=_H, names=("a", "b"), **kwargs)


def test_non_numeric_state_names_the_argument():
    s = m.MetriplecticSystem(J=None, G=None, H=_H, S=_H, names=("a", "b"))
    with pytest.raises(ValueError, match=r"z0: expected 2 numbers"):
        s.check_state(["x", "y"], "z0")
    with pytest.raises(ValueError, match=r"z0: every component must be finite"):
        s.check_state([np.nan, 1.0], "z0")


@pytest.mark.parametrize(
    ("args", "culprit"),
    [
        (["simulate", "rigid-body", "--inertia", "1e-320", "5", "1", "--t-end", "1"], "inertia"),
        (["simulate", "friction-oscillator", "--set", "m=1e-320", "--t-end", "1"], "m"),
        (["simulate", "friction-oscillator", "--set", "q0=1e308", "--set", "p0=1e308"], "z0"),
        (["simulate", "rigid-body", "--gain", "1e308", "--t-end", "1"], "k"),
        (["equilibria", "rigid-body", "--L-norm", "1e200"], "L_norm"),
        (["equilibria", "rigid-body", "--inertia", "1e-300", "5", "1"], "inertia"),
    ],
)
def test_overflow_blames_the_input_it_came_from(args, culprit, capsys):
    err = _one_line_exit_2(args, capsys)
    message = err.split("error: ", 1)[1]
    assert message.startswith(f"{culprit}: "), err
    assert "Array must not contain" not in err


def test_non_numeric_times_name_the_argument():
    from metriplectic.zoo.rigid_body import rigid_body

    with pytest.raises(ValueError, match=r"t_end: expected a finite number; got 'abc'"):
        m.integrate(rigid_body(), [0.1, 1.0, 0.1], "abc")
    with pytest.raises(ValueError, match=r"t0: expected a finite number"):
        m.integrate(rigid_body(), [0.1, 1.0, 0.1], 1.0, t0=float("nan"))
