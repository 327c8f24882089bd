r"""``metriplectic check FILE.py:NAME``: verify the metriplectic axioms of a system in a file.

``NAME`` is an attribute of the module ``FILE.py`` that is either a
:class:`~metriplectic.MetriplecticSystem` or a zero-argument function returning one, or returning
a tuple ``(system, z0)``. The axioms (:math:`J^\top = -J`, Jacobi, :math:`J\nabla S = 0`,
:math:`G^\top = G`, :math:`\zeta G \succeq 0`, :math:`G\nabla H = 0`, :math:`\dot H = 0`,
:math:`\dot S \ge 0`) are evaluated by :func:`metriplectic.checks.check_structure` at sample
states chosen as follows:

* ``--around z1 z2 ...`` given: that state and ``--samples - 1`` Gaussian draws around it, of
  relative spread ``--radius`` (default 0.1);
* otherwise, when ``NAME()`` returned ``(system, z0)``: the same around ``z0``;
* otherwise: around the all-ones state with ``--radius 1`` by default, i.e. the ones state plus
  standard-normal draws (the origin is avoided because many systems are degenerate there).

Exit status: 0 when every axiom passes, 1 when any fails, 2 for a bad argument (the message is
one line on stderr, ``metriplectic check: error: ...``).
"""

from __future__ import annotations

import argparse
import importlib.util
import inspect
import json
import math
import re
import sys
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # imported inside the functions: `check --help` must not import JAX
    import numpy as np

    from ..system import MetriplecticSystem

__all__ = ["add_parser", "run"]

_PROG = "metriplectic check"

_EPILOG = """\
samples: --around Z.. (or the z0 of a NAME() that returns (system, z0)) plus --samples - 1
Gaussian draws of relative spread --radius (default 0.1); with neither, the all-ones state plus
standard-normal draws (--radius 1). Components may also be separated by commas
(--around=-1e3,2,3).

exit status: 0 all axioms pass, 1 some axiom fails, 2 bad argument.
"""


_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


class _BadArgument(Exception):
    """A bad command-line argument: reported on one line, exit status 2."""


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register the ``check`` subcommand on an ``argparse`` subparsers object."""
    p = subparsers.add_parser(
        "check",
        help="check the metriplectic axioms of a system defined in a Python file",
        description=(
            "Check that FILE.py:NAME is a complete metriplectic system at sample states:\n"
            "J antisymmetric and Jacobi, S a Casimir, G symmetric and zeta*G semi-definite,\n"
            "G grad H = 0, dH/dt = 0 and dS/dt >= 0. NAME is a MetriplecticSystem in the file,\n"
            "or a zero-argument function returning one, or returning (system, z0)."
        ),
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("target", metavar="FILE.py:NAME", help="the file and the system's name in it")
    p.add_argument(
        "--around",
        nargs="+",
        metavar="Z",
        default=None,
        help="the state to sample around, one number per component (commas also separate)",
    )
    p.add_argument("--samples", default="8", metavar="N", help="number of samples (default 8)")
    p.add_argument("--seed", default="0", metavar="S", help="random seed (default 0)")
    p.add_argument("--rtol", default="1e-10", metavar="R", help="tolerance (default 1e-10)")
    p.add_argument(
        "--radius",
        default=None,
        metavar="R",
        help="relative spread of the samples (default 0.1 around a state, 1 around ones)",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    if hasattr(p, "_negative_number_matcher"):
        # let "--around -1e3 2 3" through: argparse (before 3.13) takes "-1e3" for an option
        p._negative_number_matcher = _NEGATIVE_NUMBER
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run ``metriplectic check``; returns the exit status (0 pass, 1 fail, 2 bad argument)."""
    try:
        return _run(args)
    except _BadArgument as exc:
        message = " ".join(str(exc).split())
        print(f"{_PROG}: error: {message}", file=sys.stderr)
        return 2


# ---------------------------------------------------------------------------- argument parsing


def _parse_int(text: str, label: str, minimum: int) -> int:
    try:
        value = int(str(text).strip())
    except ValueError:
        value = None
    if value is None or value < minimum:
        raise _BadArgument(f"{label}: expected an integer >= {minimum}; got {text!r}")
    return value


def _parse_float(text: str, label: str, *, positive: bool) -> float:
    try:
        value = float(str(text).strip())
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < 0 or (positive and value == 0):
        wanted = "a finite number > 0" if positive else "a finite number >= 0"
        raise _BadArgument(f"{label}: expected {wanted}; got {text!r}")
    return value


def _parse_state(tokens: list[str], system: MetriplecticSystem) -> np.ndarray:
    parts = [p for token in tokens for p in re.split(r"[,\s]+", token.strip()) if p]
    components = f"one per component {list(system.names)}"
    values = []
    for part in parts:
        try:
            values.append(float(part))
        except ValueError:
            raise _BadArgument(
                f"--around: expected {system.dim} numbers, {components}; got {part!r}"
            ) from None
    if len(values) != system.dim:
        raise _BadArgument(
            f"--around: expected {system.dim} numbers, {components}; got {len(values)}"
        )
    if not all(math.isfinite(v) for v in values):
        raise _BadArgument(f"--around: every component must be finite; got {values}")
    import numpy as np

    return np.asarray(values, dtype=np.float64)


def _split_target(target: str) -> tuple[Path, str]:
    example = "e.g. systems.py:rigid_body"
    if ":" not in target:
        raise _BadArgument(
            f"FILE.py:NAME: expected a Python file and a name separated by ':', {example}; "
            f"got {target!r}"
        )
    file_part, name = target.rsplit(":", 1)
    if not file_part:
        raise _BadArgument(f"FILE.py:NAME: the file is missing, {example}; got {target!r}")
    if not name.isidentifier():
        raise _BadArgument(
            f"FILE.py:NAME: NAME must be a Python identifier, {example}; got {name!r}"
        )
    path = Path(file_part)
    if not path.is_file():
        raise _BadArgument(
            f"FILE.py:NAME: no such file {file_part!r}; expected an existing .py file"
        )
    if path.suffix != ".py":
        raise _BadArgument(f"FILE.py:NAME: expected a .py file; got {file_part!r}")
    return path, name


def _load_module(path: Path) -> ModuleType:
    stem = re.sub(r"\W", "_", path.stem)
    module_name = f"_metriplectic_check_{stem}_{abs(hash(str(path.resolve())))}"
    spec = importlib.util.spec_from_file_location(module_name, path)
    if spec is None or spec.loader is None:  # pragma: no cover - .py files always get a loader
        raise _BadArgument(f"FILE.py:NAME: cannot load {str(path)!r} as a Python module")
    module = importlib.util.module_from_spec(spec)
    folder = str(path.resolve().parent)
    sys.modules[module_name] = module
    sys.path.insert(0, folder)
    try:
        spec.loader.exec_module(module)
    except BaseException as exc:  # user code may raise anything, even SystemExit
        sys.modules.pop(module_name, None)
        if isinstance(exc, KeyboardInterrupt):
            raise
        raise _BadArgument(
            f"FILE.py:NAME: importing {str(path)!r} failed: {type(exc).__name__}: {exc}"
        ) from None
    finally:
        if folder in sys.path:
            sys.path.remove(folder)
    return module


def _candidates(module: ModuleType) -> list[str]:
    from ..system import MetriplecticSystem

    out = []
    for key, value in vars(module).items():
        if key.startswith("_"):
            continue
        is_local_function = inspect.isfunction(value) and value.__module__ == module.__name__
        if isinstance(value, MetriplecticSystem) or is_local_function:
            out.append(key)
    return out


def _resolve(module: ModuleType, name: str, path: Path) -> tuple[MetriplecticSystem, Any]:
    from ..system import MetriplecticSystem

    expected = "a MetriplecticSystem or a zero-argument function returning one or (system, z0)"
    if not hasattr(module, name):
        raise _BadArgument(
            f"NAME: {name!r} is not defined in {str(path)!r}; valid: {_candidates(module)}"
        )
    obj = getattr(module, name)
    if isinstance(obj, MetriplecticSystem):
        return obj, None
    if not callable(obj):
        raise _BadArgument(f"NAME: {name!r} must be {expected}; got {type(obj).__name__}")
    try:
        inspect.signature(obj).bind()
    except TypeError:
        raise _BadArgument(
            f"NAME: {name}() must take no arguments ({expected}); its signature is "
            f"{name}{inspect.signature(obj)}"
        ) from None
    except ValueError:  # pragma: no cover - builtins without a signature
        pass
    try:
        result = obj()
    except Exception as exc:  # user code may raise anything
        raise _BadArgument(f"NAME: calling {name}() failed: {type(exc).__name__}: {exc}") from None
    if isinstance(result, MetriplecticSystem):
        return result, None
    if (
        isinstance(result, tuple)
        and len(result) == 2
        and isinstance(result[0], MetriplecticSystem)
    ):
        system, z0 = result
        try:
            z0 = system.check_state(z0, f"z0 returned by {name}()")
        except ValueError as exc:
            raise _BadArgument(f"NAME: {exc}") from None
        if z0.shape != (system.dim,):
            raise _BadArgument(
                f"NAME: the z0 returned by {name}() must have shape ({system.dim},); "
                f"got {z0.shape}"
            )
        return system, z0
    raise _BadArgument(f"NAME: {name}() must return {expected}; got {type(result).__name__}")


# ---------------------------------------------------------------------------- the command


def _run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..checks import check_structure

    samples = _parse_int(args.samples, "--samples", 1)
    seed = _parse_int(args.seed, "--seed", 0)
    rtol = _parse_float(args.rtol, "--rtol", positive=True)
    radius = None if args.radius is None else _parse_float(args.radius, "--radius", positive=False)

    path, name = _split_target(args.target)
    system, z0 = _resolve(_load_module(path), name, path)

    if args.around is not None:
        around = _parse_state(args.around, system)
    else:
        around = z0
    if radius is None:
        radius = 0.1 if around is not None else 1.0
    if around is None:
        around = np.ones(system.dim)

    try:
        report = check_structure(
            system, around=around, n_samples=samples, radius=radius, seed=seed, rtol=rtol
        )
    except Exception as exc:  # the user's functions may raise anything
        raise _BadArgument(
            f"NAME: evaluating {name} failed: {type(exc).__name__}: {exc}"
        ) from None

    if args.json:
        print(json.dumps(report.to_dict(), indent=2))
    else:
        print(report.format_table())
    return 0 if report.passed else 1
