"""Shared command-line plumbing: one-line errors with exit code 2, number parsing, JSON output."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any, NoReturn

__all__ = ["ArgumentParser", "UsageError", "check_out_dir", "check_out_file", "emit_json",
           "finite_float", "positive_float", "positive_int"]


class UsageError(Exception):
    """Bad input from the user: reported as one line on stderr, exit code 2."""


class ArgumentParser(argparse.ArgumentParser):
    """argparse with a single-line error message (``prog: error: ...``) and exit code 2."""

    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def finite_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return v


def positive_float(text: str) -> float:
    v = finite_float(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return v


def positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def emit_json(obj: Any) -> None:
    """Print ``obj`` as JSON on stdout (NaN and infinities become null)."""
    from ..trajectory import _jsonable

    sys.stdout.write(json.dumps(_jsonable(obj)) + "\n")


def check_out_file(path: str | None, option: str = "--out",
                   suffixes: tuple[str, ...] | None = (".nc",)) -> None:
    """Refuse an unusable output file before a long run starts (one line, exit code 2)."""
    if path is None:
        return
    from ..io import OutputPathError, check_output_file

    try:
        check_output_file(path, option, suffixes)
    except OutputPathError as exc:
        raise UsageError(str(exc)) from None


def check_out_dir(path: str | None, option: str = "--out") -> None:
    """Refuse an unusable output directory before a long run starts (one line, exit code 2)."""
    if path is None:
        return
    from ..io import OutputPathError, check_output_dir

    try:
        check_output_dir(path, option)
    except OutputPathError as exc:
        raise UsageError(str(exc)) from None
