"""Input validation shared by the library and the command line: every error names its cause.

Two kinds of checks live here.

* **Where a value enters** (:func:`finite_float`, :func:`positive_float`, :func:`positive_int`):
  a value that is not a number, not finite, or of the wrong sign is a one-line
  :class:`ValueError` naming the argument and what would be valid, instead of NumPy's bare
  "could not convert string to float".
* **When a derived quantity overflows** (:func:`raise_non_finite`): the energy at the initial
  state, a linearisation, a rate. The message names the inputs the quantity came from and puts
  first those of extreme magnitude, which are the likely culprits (an inertia of 1e-320 makes
  :math:`H = L^2/2I` overflow; the state is then not to blame).
"""

from __future__ import annotations

import math
import numbers
import operator
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["extreme_inputs", "finite_float", "positive_float", "positive_int", "raise_non_finite"]

#: Magnitudes beyond which an input is "extreme": squares and products of such numbers over- or
#: underflow float64 (max ~1.8e308, smallest normal ~2.2e-308).
EXTREME_LARGE = 1e100
EXTREME_SMALL = 1e-100


def _real(name: str, value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (numbers.Real, np.ndarray, str)):
        try:
            value = float(value)  # 0-d arrays, NumPy and JAX scalars
        except (TypeError, ValueError):
            raise ValueError(f"{name}: expected {what}; got {value!r}") from None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {what}; got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name}: expected {what}; got {value!r}")
    return v


def finite_float(name: str, value: Any) -> float:
    """``value`` as a finite float, or a one-line error naming ``name``."""
    return _real(name, value, "a finite number")


def positive_float(name: str, value: Any) -> float:
    """``value`` as a finite float > 0, or a one-line error naming ``name``."""
    v = _real(name, value, "a positive finite number")
    if v <= 0:
        raise ValueError(f"{name}: expected a positive finite number; got {value!r}")
    return v


def positive_int(name: str, value: Any) -> int:
    """``value`` as an integer >= 1 (integral floats accepted), or a one-line error."""
    if isinstance(value, bool):
        raise ValueError(f"{name}: expected an integer >= 1; got {value!r}")
    try:
        out = operator.index(value)
    except TypeError:
        if isinstance(value, float) and value.is_integer():
            out = int(value)
        else:
            raise ValueError(f"{name}: expected an integer >= 1; got {value!r}") from None
    if out < 1:
        raise ValueError(f"{name}: expected an integer >= 1; got {value!r}")
    return out


def _magnitudes(value: Any) -> np.ndarray:
    try:
        arr = np.abs(np.asarray(value, dtype=np.float64)).ravel()
    except (TypeError, ValueError):
        return np.zeros(0)
    return arr


def extreme_inputs(inputs: Mapping[str, Any]) -> list[str]:
    """Names of the inputs with a component of extreme magnitude (or a non-finite one)."""
    out = []
    for name, value in inputs.items():
        mag = _magnitudes(value)
        nonzero = mag[mag > 0]
        if (not np.all(np.isfinite(mag))) or np.any(nonzero > EXTREME_LARGE) or np.any(
            nonzero < EXTREME_SMALL
        ):
            out.append(name)
    return out


def _show(value: Any) -> str:
    arr = np.asarray(value, dtype=np.float64)
    if arr.size > 6:
        return f"array{tuple(arr.shape)} in [{arr.min():.3g}, {arr.max():.3g}]"
    return repr(arr.tolist())


def raise_non_finite(quantity: str, inputs: Mapping[str, Any], *, blame: str | None = None,
                     advice: str = "") -> None:
    """Raise a one-line :class:`ValueError`: ``quantity`` is not finite, and which inputs made it.

    ``inputs`` maps input names (as the user knows them: ``inertia``, ``z0``) to their values.
    The first name in the message is the culprit: an input of extreme magnitude if there is one,
    else ``blame`` (default: the first input).
    """
    extreme = extreme_inputs(inputs)
    names = list(inputs)
    culprit = extreme[0] if extreme else (blame or names[0])
    shown = ", ".join(f"{n} = {_show(inputs[n])}" for n in [culprit] +
                      [n for n in names if n != culprit])
    why = (f"{', '.join(extreme)} of extreme magnitude" if extreme
           else "the combination of inputs")
    tail = f"; {advice}" if advice else ""
    raise ValueError(f"{culprit}: {quantity} is not finite (overflow from {why}) for {shown}"
                     f"{tail}")
