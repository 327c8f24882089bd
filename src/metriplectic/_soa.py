r"""Structure-of-arrays evaluation of a small vector field: one elementwise program for all lanes.

For an ensemble of :math:`B` states of a system with :math:`n` components, ``jax.vmap`` of the
vector field turns every small tensor operation of one state (the :math:`3\times3` Poisson and
metric tensors of the rigid body, their products with gradients) into a *batched* operation of
tiny extent (a batched :math:`3\times3` matrix-vector product, say), which XLA's CPU backend
runs as a generic loop nest with poor fusion: most of the time goes to memory traffic between
small kernels, not to arithmetic.

Here the field of ONE state is traced to a jaxpr once, and that jaxpr is evaluated with every
array of shape ``S`` represented as a NumPy object array of shape ``S`` whose entries are
lane vectors of shape ``(B,)`` (or scalars shared by all lanes). Every primitive then becomes a
handful of elementwise operations on lane vectors, which XLA fuses into a few loops over the
lanes, and known constants are folded on the way: a product with a structure constant that is
0 is never formed (the Levi-Civita tensor of so(3) has 6 non-zero entries out of 27).

Only a fixed list of primitives is supported (the elementwise ones, broadcasting, reshaping,
slicing, reductions, ``dot_general`` and nested ``jit``); a field using anything else raises
:class:`Unsupported`, and the caller falls back to ``jax.vmap``.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.extend.core import Literal as _Literal

__all__ = ["Unsupported", "soa_field", "soa_field_lanes"]

_NUM = (int, float, bool, np.number, np.bool_)
#: Above this many scalar entries in one intermediate the elementwise expansion is not worth it.
MAX_ENTRIES = 4096


class Unsupported(Exception):
    """The field uses a primitive (or a size) the structure-of-arrays evaluator does not handle."""


def _const(x: Any) -> bool:
    return isinstance(x, _NUM)


def _mul(a: Any, b: Any) -> Any:
    if _const(a):
        if a == 0:
            return 0.0
        if a == 1:
            return b
        if _const(b):
            return a * b
    if _const(b):
        if b == 0:
            return 0.0
        if b == 1:
            return a
    return a * b


def _add(a: Any, b: Any) -> Any:
    if _const(a) and a == 0:
        return b
    if _const(b) and b == 0:
        return a
    return a + b


def _sub(a: Any, b: Any) -> Any:
    if _const(b) and b == 0:
        return a
    if _const(a) and a == 0:
        return -b
    return a - b


def _div(a: Any, b: Any) -> Any:
    if _const(a) and a == 0:
        return 0.0
    if _const(b) and b == 1:
        return a
    return a / b


def _unary(fn_np: Callable, fn_jnp: Callable) -> Callable:
    def apply(a: Any) -> Any:
        return fn_np(a) if _const(a) else fn_jnp(a)

    return apply


def _binary(fn_np: Callable, fn_jnp: Callable) -> Callable:
    def apply(a: Any, b: Any) -> Any:
        return fn_np(a, b) if _const(a) and _const(b) else fn_jnp(a, b)

    return apply


_ELEMENTWISE1 = {
    "neg": _unary(operator.neg, operator.neg),
    "exp": _unary(math.exp, jnp.exp),
    "exp2": _unary(lambda a: 2.0**a, jnp.exp2),
    "expm1": _unary(math.expm1, jnp.expm1),
    "log": _unary(math.log, jnp.log),
    "log1p": _unary(math.log1p, jnp.log1p),
    "sin": _unary(math.sin, jnp.sin),
    "cos": _unary(math.cos, jnp.cos),
    "tan": _unary(math.tan, jnp.tan),
    "tanh": _unary(math.tanh, jnp.tanh),
    "sinh": _unary(math.sinh, jnp.sinh),
    "cosh": _unary(math.cosh, jnp.cosh),
    "asin": _unary(math.asin, jnp.arcsin),
    "acos": _unary(math.acos, jnp.arccos),
    "atan": _unary(math.atan, jnp.arctan),
    "sqrt": _unary(math.sqrt, jnp.sqrt),
    "rsqrt": _unary(lambda a: 1.0 / math.sqrt(a), jax.lax.rsqrt),
    "abs": _unary(abs, jnp.abs),
    "sign": _unary(np.sign, jnp.sign),
    "square": _unary(lambda a: a * a, jnp.square),
    "logistic": _unary(lambda a: 1.0 / (1.0 + math.exp(-a)), jax.nn.sigmoid),
    "not": _unary(np.logical_not, jnp.logical_not),
    "floor": _unary(math.floor, jnp.floor),
    "ceil": _unary(math.ceil, jnp.ceil),
    "copy": lambda a: a,
    "copy_p": lambda a: a,
    "real": lambda a: a,
    "stop_gradient": lambda a: a,
}
_ELEMENTWISE2 = {
    "add": _add,
    "add_any": _add,
    "sub": _sub,
    "mul": _mul,
    "div": _div,
    "pow": _binary(operator.pow, jnp.power),
    "max": _binary(max, jnp.maximum),
    "min": _binary(min, jnp.minimum),
    "atan2": _binary(math.atan2, jnp.arctan2),
    "rem": _binary(math.fmod, jnp.fmod),
    "nextafter": _binary(np.nextafter, jnp.nextafter),
    "eq": _binary(operator.eq, operator.eq),
    "ne": _binary(operator.ne, operator.ne),
    "lt": _binary(operator.lt, operator.lt),
    "le": _binary(operator.le, operator.le),
    "gt": _binary(operator.gt, operator.gt),
    "ge": _binary(operator.ge, operator.ge),
    "and": _binary(np.logical_and, jnp.logical_and),
    "or": _binary(np.logical_or, jnp.logical_or),
}


def _obj(shape: Sequence[int], fill: Any = 0.0) -> np.ndarray:
    out = np.empty(tuple(shape), dtype=object)
    out.fill(fill)
    return out


def _from_value(value: Any) -> np.ndarray:
    """A concrete array (constant entries) or a traced one (entries indexed out of it)."""
    try:
        arr = np.asarray(value)
    except Exception:  # a tracer of the enclosing computation: keep it symbolic, entry by entry
        shape = tuple(np.shape(value))
        if math.prod(shape) > MAX_ENTRIES:
            raise Unsupported(f"a traced constant of shape {shape} is too large") from None
        out = _obj(shape)
        for idx in np.ndindex(*shape):
            out[idx] = value[idx] if shape else value
        return out
    if arr.size > MAX_ENTRIES:
        raise Unsupported(f"a constant of shape {arr.shape} is too large")
    out = _obj(arr.shape)
    for idx in np.ndindex(*arr.shape):
        out[idx] = arr[idx].item()
    return out


def _map(fn: Callable, *arrays: np.ndarray) -> np.ndarray:
    arrays = np.broadcast_arrays(*arrays)
    out = _obj(arrays[0].shape)
    for idx in np.ndindex(*out.shape):
        out[idx] = fn(*(a[idx] for a in arrays))
    return out


def _sum(items: Sequence[Any]) -> Any:
    acc: Any = 0.0
    for item in items:
        acc = _add(acc, item)
    return acc


def _dot_general(lhs: np.ndarray, rhs: np.ndarray, dimension_numbers: Any) -> np.ndarray:
    (lc, rc), (lb, rb) = dimension_numbers
    lf = [d for d in range(lhs.ndim) if d not in lc and d not in lb]
    rf = [d for d in range(rhs.ndim) if d not in rc and d not in rb]
    lt = lhs.transpose(list(lb) + lf + list(lc))
    rt = rhs.transpose(list(rb) + rf + list(rc))
    nb, nlf, nrf = len(lb), len(lf), len(rf)
    out_shape = lt.shape[:nb] + lt.shape[nb:nb + nlf] + rt.shape[nb:nb + nrf]
    csh = lt.shape[nb + nlf:]
    out = _obj(out_shape)
    for idx in np.ndindex(*out_shape):
        b, i, j = idx[:nb], idx[nb:nb + nlf], idx[nb + nlf:]
        out[idx] = _sum([_mul(lt[b + i + k], rt[b + j + k]) for k in np.ndindex(*csh)])
    return out


def _eval(jaxpr: Any, consts: Sequence[Any], args: Sequence[np.ndarray]) -> list[np.ndarray]:
    env: dict[Any, np.ndarray] = {}

    def read(v: Any) -> np.ndarray:
        if isinstance(v, _Literal):
            return _from_value(v.val)
        return env[v]

    for v, c in zip(jaxpr.constvars, consts):
        env[v] = _from_value(c)
    for v, a in zip(jaxpr.invars, args):
        env[v] = a
    for eqn in jaxpr.eqns:
        ins = [read(v) for v in eqn.invars]
        outs = _apply(eqn, ins)
        for v, o in zip(eqn.outvars, outs):
            if math.prod(o.shape) > MAX_ENTRIES:
                raise Unsupported(f"an intermediate of shape {o.shape} is too large")
            env[v] = o
    return [read(v) for v in jaxpr.outvars]


def _apply(eqn: Any, ins: list[np.ndarray]) -> list[np.ndarray]:
    name, p = eqn.primitive.name, eqn.params
    if name in _ELEMENTWISE1:
        return [_map(_ELEMENTWISE1[name], ins[0])]
    if name in _ELEMENTWISE2:
        return [_map(_ELEMENTWISE2[name], ins[0], ins[1])]
    if name == "integer_pow":
        y = p["y"]

        def ipow(a: Any) -> Any:
            if _const(a):
                return a**y
            if y == 2:
                return a * a
            return a**y

        return [_map(ipow, ins[0])]
    if name == "convert_element_type":
        dtype = np.dtype(p["new_dtype"])

        def conv(a: Any) -> Any:
            if _const(a):
                return dtype.type(a).item()
            return a.astype(dtype) if a.dtype != dtype else a

        return [_map(conv, ins[0])]
    if name == "select_n":
        which, *cases = ins

        def sel(w: Any, *cs: Any) -> Any:
            if _const(w):
                return cs[int(w)]
            if len(cs) == 2:
                return jnp.where(w, cs[1], cs[0])
            return jax.lax.select_n(w, *cs)

        return [_map(sel, which, *cases)]
    if name == "broadcast_in_dim":
        shape, dims = tuple(p["shape"]), tuple(p["broadcast_dimensions"])
        src = ins[0]
        expanded = [1] * len(shape)
        for k, d in enumerate(dims):
            expanded[d] = src.shape[k]
        return [np.broadcast_to(src.reshape(expanded), shape).copy()]
    if name == "reshape":
        return [ins[0].reshape(tuple(p["new_sizes"]))]
    if name == "squeeze":
        return [np.squeeze(ins[0], axis=tuple(p["dimensions"]))]
    if name == "expand_dims":
        return [np.expand_dims(ins[0], tuple(p["dimensions"]))]
    if name == "transpose":
        return [ins[0].transpose(tuple(p["permutation"]))]
    if name == "slice":
        strides = p["strides"] or (1,) * ins[0].ndim
        index = tuple(slice(s, e, k) for s, e, k in
                      zip(p["start_indices"], p["limit_indices"], strides))
        return [ins[0][index].copy()]
    if name == "concatenate":
        return [np.concatenate(ins, axis=p["dimension"])]
    if name == "stack":
        return [np.stack(ins, axis=p["axis"])]
    if name == "pad":
        src, value = ins[0], ins[1][()]
        out = src
        for axis, (lo, hi, interior) in enumerate(p["padding_config"]):
            if interior or lo < 0 or hi < 0:
                raise Unsupported("pad with interior or negative padding")
            shape_lo = list(out.shape)
            shape_lo[axis] = lo
            shape_hi = list(out.shape)
            shape_hi[axis] = hi
            out = np.concatenate([_obj(shape_lo, value), out, _obj(shape_hi, value)], axis=axis)
        return [out]
    if name in ("reduce_sum", "reduce_max", "reduce_min"):
        axes = tuple(p["axes"])
        src = ins[0]
        keep = [d for d in range(src.ndim) if d not in axes]
        moved = src.transpose(keep + list(axes))
        flat = moved.reshape(moved.shape[:len(keep)] + (-1,))
        out = _obj(flat.shape[:-1])
        for idx in np.ndindex(*out.shape):
            items = list(flat[idx])
            if name == "reduce_sum":
                out[idx] = _sum(items)
            else:
                op = ELEMENTWISE_MAX if name == "reduce_max" else ELEMENTWISE_MIN
                acc = items[0]
                for it in items[1:]:
                    acc = op(acc, it)
                out[idx] = acc
        return [out]
    if name == "dot_general":
        return [_dot_general(ins[0], ins[1], p["dimension_numbers"])]
    if name == "iota":
        shape, dim = tuple(p["shape"]), p["dimension"]
        out = _obj(shape)
        for idx in np.ndindex(*shape):
            out[idx] = idx[dim]
        return [out]
    if name in ("pjit", "jit", "closed_call", "core_call", "remat", "checkpoint"):
        sub = p.get("jaxpr") or p.get("call_jaxpr")
        inner = sub.jaxpr if hasattr(sub, "jaxpr") else sub
        consts = sub.consts if hasattr(sub, "consts") else ()
        return _eval(inner, consts, ins)
    if name in ("custom_jvp_call", "custom_vjp_call", "custom_vjp_call_jaxpr"):
        sub = p.get("call_jaxpr") or p.get("fun_jaxpr")
        return _eval(sub.jaxpr, sub.consts, ins[: len(sub.jaxpr.invars)])
    raise Unsupported(f"primitive {name!r}")


ELEMENTWISE_MAX = _ELEMENTWISE2["max"]
ELEMENTWISE_MIN = _ELEMENTWISE2["min"]


def soa_field(fn: Callable[[jax.Array], jax.Array], n: int, dtype: Any = jnp.float64
              ) -> Callable[[jax.Array], jax.Array]:
    """``F(Z)`` on ``(n, B)`` from ``fn(z)`` on ``(n,)``, evaluated component by component.

    Traces ``fn`` once (at the first call, inside the caller's trace); raises
    :class:`Unsupported` when the field cannot be expanded, so callers can fall back to vmap.
    """
    closed = jax.make_jaxpr(fn)(jnp.zeros(n, dtype))
    if len(closed.jaxpr.outvars) != 1 or tuple(closed.out_avals[0].shape) != (n,):
        raise Unsupported("the field must return one array of shape (n,)")

    def field(Z: jax.Array) -> jax.Array:
        lanes = Z.shape[1]
        arg = _obj((n,))
        for i in range(n):
            arg[i] = Z[i]
        (out,) = _eval(closed.jaxpr, closed.consts, [arg])
        rows = []
        for i in range(n):
            v = out[i]
            rows.append(jnp.broadcast_to(jnp.asarray(v, dtype), (lanes,)))
        return jnp.stack(rows)

    jax.make_jaxpr(field)(jnp.zeros((n, 2), dtype))  # a dry run: Unsupported surfaces here
    return field


def soa_field_lanes(fn: Callable[[jax.Array, Any], jax.Array], n: int, params: Any,
                    dtype: Any = jnp.float64) -> Callable[[jax.Array, Any], jax.Array]:
    """As :func:`soa_field` for ``fn(z, params)`` whose parameters differ from lane to lane.

    ``params`` is an example pytree (one lane's values, for tracing); the returned
    ``F(Z, lane_params)`` takes every leaf with an extra LAST axis of length ``B``.
    """
    leaves, treedef = jax.tree_util.tree_flatten(params)
    closed = jax.make_jaxpr(lambda z, *ls: fn(z, jax.tree_util.tree_unflatten(treedef, ls)))(
        jnp.zeros(n, dtype), *leaves)
    if len(closed.jaxpr.outvars) != 1 or tuple(closed.out_avals[0].shape) != (n,):
        raise Unsupported("the field must return one array of shape (n,)")

    def field(Z: jax.Array, lane_params: Any) -> jax.Array:
        lanes = Z.shape[1]
        arg = _obj((n,))
        for i in range(n):
            arg[i] = Z[i]
        args = [arg]
        for leaf in jax.tree_util.tree_leaves(lane_params):
            shape = tuple(leaf.shape[:-1])
            entries = _obj(shape)
            for idx in np.ndindex(*shape):
                entries[idx] = leaf[idx]
            args.append(entries)
        (out,) = _eval(closed.jaxpr, closed.consts, args)
        return jnp.stack([jnp.broadcast_to(jnp.asarray(out[i], dtype), (lanes,))
                          for i in range(n)])

    probe = jax.tree_util.tree_map(lambda a: jnp.zeros(jnp.shape(a) + (2,), dtype), params)
    jax.make_jaxpr(field)(jnp.zeros((n, 2), dtype), probe)  # Unsupported surfaces here
    return field
