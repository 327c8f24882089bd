r"""The result of an integration: times, states, energy and entropy along the path, statistics.

A :class:`Trajectory` holds

* ``t``: saved times, shape ``(T,)`` (``(B, T)`` for a batch integrated to one end time per
  member);
* ``z``: states, shape ``(T, n)`` for one initial condition or ``(B, T, n)`` for a batch
  (``None`` for a run with ``save_states=False``, which keeps its end state alone, ``z_end``,
  shape ``(n,)`` or ``(B, n)``; in NetCDF the variables ``final_FIELD``, or ``final_state``);
* ``observables``: time series of the run's observables by name, shape ``(T, *shape)`` or
  ``(B, T, *shape)``; in NetCDF each is a variable with dims (``ic``,) ``time`` and
  ``NAME_dim0``, ...;
* ``energy``, ``entropy``: :math:`H(z(t))` and :math:`S(z(t))`, shape ``(T,)`` or ``(B, T)``;
* ``names``: component names of a flat named state (``None`` for shaped and dict states, whose
  structure is in ``layout``: :meth:`Trajectory.field` gives one field with its own shape, and
  the NetCDF file keeps each field with its own named axes); ``method``; ``params``;
* ``stats``: solver statistics (steps, rejected steps, function evaluations, Newton iterations).

It is saved as NetCDF through xarray (component names, parameters and method as attributes) or as
CSV, always atomically (see :mod:`metriplectic.io`).
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .io import atomic_path, atomic_write_text
from .state import StateLayout

__all__ = ["Trajectory"]


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if np.isfinite(v) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.bool_,)):
        return bool(value)
    return value


@dataclass
class Trajectory:
    """Times, states, energy and entropy of one integration (or a batch of them)."""

    t: np.ndarray
    z: np.ndarray | None
    energy: np.ndarray
    entropy: np.ndarray
    names: tuple[str, ...] | None
    method: str
    system: str = "system"
    params: dict[str, Any] = field(default_factory=dict)
    stats: dict[str, Any] = field(default_factory=dict)
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    layout: StateLayout | None = None
    observables: dict[str, np.ndarray] = field(default_factory=dict)
    z_end: np.ndarray | None = None  # the end state of a run without saved states

    def __post_init__(self) -> None:
        if self.layout is None:
            if self.names is None:
                raise ValueError("names: a trajectory needs component names or a layout")
            self.layout = StateLayout.from_args(names=self.names)
        if self.names is None and self.layout.kind == "names":
            self.names = self.layout.names

    def field(self, name: str = "state") -> np.ndarray:
        """One field of the saved states with its own shape, ``(..., T, *shape)``.

        For an array state the field is ``"state"``; for a dict state, one of its names.
        """
        assert self.layout is not None
        keys = [k for k, _ in self.layout.fields]
        if name not in keys:
            raise KeyError(f"field: unknown {name!r}; valid: {keys}")
        out = self.layout.unravel_numpy(self._states())
        return out if self.layout.kind != "fields" else out[name]

    @property
    def batched(self) -> bool:
        """True when ``z`` holds several initial conditions, shape ``(B, T, n)``."""
        return np.ndim(self.energy) == 2

    def _states(self) -> np.ndarray:
        if self.z is None:
            raise ValueError("z: this run kept no states (save_states=False); its observables "
                             f"are {sorted(self.observables)}")
        return self.z

    @property
    def z_final(self) -> np.ndarray:
        """Last saved state(s); for a run without saved states, the state at its end."""
        if self.z is None and self.z_end is not None:
            return self.z_end
        return self._states()[..., -1, :]

    def component(self, name: str) -> np.ndarray:
        """Time series of one named component."""
        if self.names is None:
            raise KeyError(f"component: this state has no component names; use field() with "
                           f"one of {[k for k, _ in self.layout.fields]}")
        if name not in self.names:
            raise KeyError(f"component: unknown {name!r}; valid: {list(self.names)}")
        return self._states()[..., self.names.index(name)]

    def energy_error(self) -> np.ndarray:
        r"""Relative energy error :math:`|H(t) - H(0)| / |H(0)|` (absolute where :math:`H(0)=0`)."""
        h0 = self.energy[..., :1]
        scale = np.where(h0 != 0, np.abs(h0), 1.0)
        return np.abs(self.energy - h0) / scale

    def _repr_html_(self) -> str:
        r"""A notebook summary: system, size, times, steps, energy drift, entropy change, method.

        The energy drift is :math:`\max_t |H(t) - H(0)|/|H(0)|` (over all initial conditions of
        a batch), the entropy change :math:`S(t_\mathrm{end}) - S(0)` (its range for a batch).
        """
        import html

        assert self.layout is not None
        n = self.layout.size
        dS = np.asarray(self.entropy[..., -1] - self.entropy[..., 0], dtype=float)
        change = (f"{float(dS):.6g}" if dS.ndim == 0
                  else f"{float(dS.min()):.6g} to {float(dS.max()):.6g}")
        rows = [("system", self.system), ("method", self.method), ("n", n)]
        if self.batched:
            rows.append(("initial conditions", self.energy.shape[0]))
        rows += [("saved times", self.t.size),
                 ("t", f"{float(self.t[0]):g} to {float(self.t[-1]):g}" if self.t.size else ""),
                 ("steps", self.stats.get("steps", "")),
                 ("max |H - H(0)| / |H(0)|", f"{float(np.max(self.energy_error())):.3e}"),
                 ("S(end) - S(0)", change)]
        body = "".join(f'<tr><th style="text-align:left">{html.escape(str(k))}</th>'
                       f'<td style="text-align:left">{html.escape(str(v))}</td></tr>'
                       for k, v in rows)
        return f'<table class="metriplectic-trajectory">{body}</table>'

    # ------------------------------------------------------------------ export
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dictionary: "t", "state", "state_names", "energy", "entropy", ...."""
        out: dict[str, Any] = {
            "system": self.system,
            "method": self.method,
            "state_names": None if self.names is None else list(self.names),
            "t": self.t,
            "state": self.z,
            "energy": self.energy,
            "entropy": self.entropy,
            "params": self.params,
            "stats": self.stats,
        }
        if self.observables:
            out["observables"] = self.observables
        for key, value in self.extras.items():
            out[key] = value
        return _jsonable(out)

    def to_json(self) -> str:
        """:meth:`to_dict` as a JSON string."""
        return json.dumps(self.to_dict())

    def to_dataset(self) -> Any:
        """An :class:`xarray.Dataset`: dims (``ic``,) ``time`` and ``component`` or field axes."""
        import xarray as xr

        assert self.layout is not None
        if np.ndim(self.t) != 1:
            raise ValueError(f"t: a batch with one end time per member has one time grid per "
                             f"member, shape {np.shape(self.t)}; save its members one by one")
        dims_scalar = ("ic", "time") if self.batched else ("time",)
        data_vars: dict[str, Any] = {
            "energy": (dims_scalar, self.energy),
            "entropy": (dims_scalar, self.entropy),
        }
        coords: dict[str, Any] = {"time": self.t}
        if self.z is None:
            if self.z_end is not None:  # the end state alone: what a continued run starts from
                lead = ("ic",) if self.batched else ()
                for key, (dims, part) in self._end_parts().items():
                    data_vars[f"final_{key}"] = (lead + dims, part)
        elif self.layout.kind == "names":
            data_vars["state"] = (dims_scalar + ("component",), self.z)
            coords["component"] = list(self.names or ())
        else:
            # each field with its own named axes, e.g. state(time, particle, component)
            parts = self.layout.unravel_numpy(self.z)
            parts = parts if self.layout.kind == "fields" else {"state": parts}
            for (key, _), dims in zip(self.layout.fields, self.layout.dims):
                data_vars[key] = (dims_scalar + dims, parts[key])
        for key, value in self.observables.items():
            value = np.asarray(value)
            own = tuple(f"{key}_dim{i}" for i in range(value.ndim - len(dims_scalar)))
            data_vars[key] = (dims_scalar + own, value)
        for key, value in self.extras.items():
            value = np.asarray(value)
            if value.shape[: len(dims_scalar)] == self.energy.shape:
                extra_dims = tuple(f"{key}_dim{i}" for i in range(value.ndim - len(dims_scalar)))
                data_vars[key] = (dims_scalar + extra_dims, value)
        attrs: dict[str, Any] = {
            "command": "simulate",  # the file layout of `metriplectic simulate` (see load)
            "system": self.system,
            "method": self.method,
            "params_json": json.dumps(_jsonable(self.params)),
            "stats_json": json.dumps(_jsonable(self.stats)),
            "conventions": "dz/dt = J grad H + zeta G grad S, zeta G positive semi-definite",
            "layout_json": json.dumps(_layout_to_json(self.layout)),
            "observables_json": json.dumps(sorted(self.observables)),
            "states_saved": int(self.z is not None),
        }
        for key, value in self.params.items():
            arr = np.asarray(value, dtype=float)
            attrs[f"param_{key}"] = arr if arr.ndim else float(arr)
        return xr.Dataset(data_vars, coords=coords, attrs=attrs)

    def _end_parts(self) -> dict[str, tuple[tuple[str, ...], np.ndarray]]:
        """The end state by field: ``{key: (dims, array)}`` (``state`` for a flat or array
        state)."""
        assert self.layout is not None and self.z_end is not None
        if self.layout.kind == "names":
            return {"state": (("component",), np.asarray(self.z_end))}
        parts = self.layout.unravel_numpy(np.asarray(self.z_end))
        parts = parts if self.layout.kind == "fields" else {"state": parts}
        return {key: (dims, parts[key]) for (key, _), dims in zip(self.layout.fields,
                                                                  self.layout.dims)}

    def to_csv_text(self) -> str:
        """CSV with one row per saved time (and initial condition): t, components, H, S."""
        buf = io.StringIO()
        w = csv.writer(buf)
        if self.names is None:
            raise ValueError("out: CSV holds flat named states only; save a shaped state as .nc")
        if self.z is None:
            raise ValueError("out: CSV holds states; a run without states (save_states=False) "
                             "is saved as .nc")
        header = (["ic"] if self.batched else []) + ["t", *self.names, "energy", "entropy"]
        w.writerow(header)
        zs = self.z if self.batched else self.z[None]
        hs = self.energy if self.batched else self.energy[None]
        ss = self.entropy if self.batched else self.entropy[None]
        for b in range(zs.shape[0]):
            for i, t in enumerate(self.t):
                row = ([b] if self.batched else []) + [repr(float(t))]
                row += [repr(float(v)) for v in zs[b, i]] + [repr(float(hs[b, i])),
                                                           repr(float(ss[b, i]))]
                w.writerow(row)
        return buf.getvalue()

    def save(self, path: str | Path) -> Path:
        """Save as NetCDF (``.nc``) or CSV (``.csv``), atomically."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".nc":
            ds = self.to_dataset()
            with atomic_path(path) as tmp:
                ds.to_netcdf(tmp, engine="h5netcdf")
        elif suffix == ".csv":
            atomic_write_text(path, self.to_csv_text())
        else:
            raise ValueError(f"out: unsupported file type {path.suffix!r}; valid: .nc, .csv")
        return path

    @classmethod
    def load(cls, path: str | Path, command: str = "simulate") -> Trajectory:
        """Read a trajectory saved as NetCDF by :meth:`save` (or by ``metriplectic simulate``;
        ``command``: by that command, in this layout, e.g. a checkpoint of ``landau``).

        A file of another command is one ``ValueError`` naming that command; read such files
        with :func:`metriplectic.load`.
        """
        import xarray as xr

        from ._filekind import dataset_command

        with xr.open_dataset(path, engine="h5netcdf") as ds:
            ds = ds.load()
        wrote = dataset_command(ds)
        if wrote != command:
            what = f"written by `metriplectic {wrote}`" if wrote else "not a trajectory"
            raise ValueError(f"{str(path)!r}: {what}, not a trajectory; read it with "
                             "metriplectic.load(path)")
        layout = _layout_from_json(json.loads(ds.attrs.get("layout_json", "null")), ds)
        batched = "ic" in ds["energy"].dims
        observables = {k: np.asarray(ds[k].values)
                       for k in json.loads(ds.attrs.get("observables_json", "[]"))}
        z: np.ndarray | None
        z_end = None
        if not int(ds.attrs.get("states_saved", 1)):
            z = None
            keys = ["state"] if layout.kind != "fields" else [k for k, _ in layout.fields]
            if all(f"final_{k}" in ds.data_vars for k in keys):
                lead = 1 if batched else 0
                parts = [np.asarray(ds[f"final_{k}"].values, dtype=float) for k in keys]
                z_end = np.concatenate([p.reshape(p.shape[:lead] + (-1,)) for p in parts],
                                       axis=-1)
        elif layout.kind == "names":
            z = np.asarray(ds["state"].values, dtype=float)
        else:
            parts = {k: np.asarray(ds[k].values, dtype=float) for k, _ in layout.fields}
            lead = 2 if batched else 1
            z = np.concatenate([p.reshape(p.shape[:lead] + (-1,)) for p in parts.values()],
                               axis=-1)
        return cls(
            t=np.asarray(ds["time"].values, dtype=float),
            z=z,
            energy=np.asarray(ds["energy"].values, dtype=float),
            entropy=np.asarray(ds["entropy"].values, dtype=float),
            names=layout.names,
            method=str(ds.attrs["method"]),
            system=str(ds.attrs.get("system", "system")),
            params=json.loads(ds.attrs.get("params_json", "{}")),
            stats=json.loads(ds.attrs.get("stats_json", "{}")),
            layout=layout,
            observables=observables,
            z_end=z_end,
        )


def _layout_to_json(layout: StateLayout) -> dict[str, Any]:
    return {
        "kind": layout.kind,
        "names": None if layout.names is None else list(layout.names),
        "fields": [[k, list(s)] for k, s in layout.fields],
        "dims": [list(d) for d in layout.dims],
    }


def _layout_from_json(data: Any, ds: Any) -> StateLayout:
    if data is None:  # files written before layouts existed: a flat named state
        return StateLayout.from_args(names=[str(c) for c in ds["component"].values])
    if data["kind"] == "names":
        return StateLayout.from_args(names=data["names"])
    if data["kind"] == "array":
        return StateLayout.from_args(shape=data["fields"][0][1], dims=data["dims"][0])
    return StateLayout.from_args(
        fields={k: tuple(s) for k, s in data["fields"]},
        dims={k: tuple(d) for (k, _), d in zip(data["fields"], data["dims"])},
    )
