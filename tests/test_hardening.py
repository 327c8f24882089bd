"""Extreme inputs of the kinetic commands (landau, vlasov): refused in one line naming the option.

The bad-input corpus of every other command is tests/test_bad_input.py."""

from __future__ import annotations

import pytest

from metriplectic.cli import main


def _one_line_exit_2(args, capsys):
    try:
        code = main(args)
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    return err


# ------------------------------------------------------------------ extreme inputs, table-driven
# A representative subset of benchmarks/sweep_extreme_inputs.py (which runs every numeric option
# of every command at 0, +-1e-300, +-1e300, +-1e308, inf, nan), here in-process: each refusal is
# one line naming the option, exit 2, and no warning is emitted on the way.
EXTREME_REFUSALS = [
    (["landau", "bkw2d", "--dt", "1e-300"], "--dt"),
    (["landau", "bkw2d", "--t-end", "1e300"], "--t-end"),
    (["vlasov", "landau-damping", "--k", "1e-300"], "--k"),
    (["vlasov", "landau-damping", "--alpha", "0"], "--alpha"),
]


@pytest.mark.parametrize(("args", "option"), EXTREME_REFUSALS,
                         ids=[" ".join(a[:1] + a[-2:])[:40] for a, _ in EXTREME_REFUSALS])
def test_extreme_inputs_are_refused_naming_the_option(args, option, capsys, monkeypatch):
    import warnings
    from pathlib import Path

    monkeypatch.chdir(Path(__file__).resolve().parents[1])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        err = _one_line_exit_2(args, capsys)
    assert not [str(w.message) for w in caught]
    assert err.startswith(f"metriplectic {args[0]}: ")
    assert option in err.split("error: ", 1)[1], err
