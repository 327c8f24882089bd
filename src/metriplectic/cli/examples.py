"""``metriplectic examples``: list the built-in systems.

The plain listing reads each example's name and description from the zoo's source files (the
``Example(name=..., description=...)`` literals) without importing them, so it costs no JAX
import and builds no system; ``--json`` (parameters, defaults, methods) imports the zoo. A zoo
module whose example is not written with literal strings is imported instead.
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path
from typing import Any

from ._common import emit_json


def add_parser(sub: Any) -> None:
    p = sub.add_parser("examples", help="list the built-in systems",
                       description="List the built-in systems with their parameters.")
    p.add_argument("--json", action="store_true", help='print {"examples": [...]} as JSON')
    p.set_defaults(func=run)


def _literal_examples(path: Path) -> list[tuple[str, str]] | None:
    """``(name, description)`` of every ``Example(...)`` call in ``path``; None if not literal."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id == "Example"):
            continue
        kw = {k.arg: k.value for k in node.keywords}
        try:
            name, desc = ast.literal_eval(kw["name"]), ast.literal_eval(kw["description"])
        except (KeyError, ValueError):
            return None
        if not (isinstance(name, str) and isinstance(desc, str)):
            return None
        found.append((name, desc))
    return found


def example_index() -> dict[str, str]:
    """Name -> description of every built-in example, importing only what must be imported."""
    import importlib.util

    spec = importlib.util.find_spec("metriplectic.zoo")
    assert spec is not None and spec.submodule_search_locations is not None
    out: dict[str, str] = {}
    for folder in spec.submodule_search_locations:
        for path in sorted(Path(folder).glob("*.py")):
            if path.name.startswith("_"):
                continue
            items = _literal_examples(path)
            if items is None:  # computed names or descriptions: ask the module itself
                import importlib

                module = importlib.import_module(f"metriplectic.zoo.{path.stem}")
                exs = list(getattr(module, "EXAMPLES", ()))
                if hasattr(module, "EXAMPLE"):
                    exs.append(module.EXAMPLE)
                items = [(ex.name, ex.description) for ex in exs]
            out.update(items)
    return out


def run(args: argparse.Namespace) -> int:
    if not args.json:
        index = example_index()
        width = max(len(name) for name in index)
        for name in sorted(index):
            sys.stdout.write(f"{name:<{width}}  {index[name]}\n")
        return 0

    from ..zoo import examples

    rows = []
    for name, ex in sorted(examples().items()):
        rows.append({
            "name": name,
            "description": ex.description,
            "parameters": {k: v for k, v in ex.defaults.items()},
            "t_end": ex.t_end,
            "method": ex.method,
            "reference": ex.reference,
        })
    emit_json({"examples": rows})
    return 0
