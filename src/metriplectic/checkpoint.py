r"""Long runs that survive being killed: segmented integration with atomic checkpoints.

:func:`integrate_checkpointed` integrates :math:`[t_0, t_\mathrm{end}]` in segments of the
saving grid (``n_save + 1`` equally spaced times), each one call of
:func:`metriplectic.integrate` from the last state of the one before, and after every segment
rewrites the output file atomically (:mod:`metriplectic.io`) with everything computed so far and
the attribute ``complete = 0``; the last write sets ``complete = 1``. Killed at any moment, even
by SIGKILL, the run leaves either no file or a valid NetCDF file marked incomplete, never a
corrupt one.

With ``resume=True`` an incomplete file written by the *same* run (the same system, parameters,
initial state, method, step, tolerances, end time and saving; recorded as JSON in the attribute
``run_json``) is continued from its last saved state. The segments of the resumed run are the
segments of an uninterrupted one, and each depends only on its initial state, so for the
fixed-step discrete-gradient scheme the result is identical bit for bit; an adaptive method
restarts its step-size controller at the checkpoint, as an uninterrupted segmented run does at
every segment, so it too gives the same numbers as an uninterrupted run with ``out``.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["CheckpointError", "integrate_checkpointed", "read_checkpoint", "read_partial",
           "state_digest", "write_partial"]

#: Saved intervals per segment when not given: a checkpoint about every 1/16 of the run.
_SEGMENTS = 16
#: Counters that add up over segments; the others take the largest value or the last one.
_SUMMED = ("steps", "accepted_steps", "rejected_steps", "rhs_evaluations", "newton_iterations",
           "jacobian_evaluations", "newton_stagnated_steps", "iterations", "krylov_iterations",
           "stagnated_steps", "solve_wall_s", "solve_cpu_s")
_MAXED = ("newton_iterations_max", "newton_residual_max", "iterations_max", "residual_max",
          "krylov_iterations_max")


class CheckpointError(ValueError):
    """A checkpoint that cannot be resumed (written by another run, or unreadable)."""


def state_digest(*arrays: Any) -> str:
    """A short SHA-256 of the values of ``arrays`` (as float64): what a checkpoint's record
    holds of the initial state, so that a file of a run from another start is refused."""
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(np.asarray(a), dtype=np.float64).tobytes())
    return h.hexdigest()[:32]


def _run_record(system: Any, z0: np.ndarray, t0: float, t_end: float, method: str,
                kwargs: dict[str, Any]) -> dict[str, Any]:
    params = {k: np.asarray(v).tolist() for k, v in system.params.items()}
    return {
        "system": system.name,
        "params": params,
        "zeta": float(system.zeta),
        "z0_sha256": state_digest(z0),
        "z0_shape": list(z0.shape),
        "t0": t0,
        "t_end": t_end,
        "method": method,
        **{k: v for k, v in kwargs.items() if v is not None},
    }


def read_checkpoint(path: str | Path, command: str = "simulate"
                    ) -> tuple[Any, dict[str, Any], bool]:
    """``(trajectory, run record, complete)`` of a file of :func:`integrate_checkpointed`
    (stamped as written by ``metriplectic COMMAND``)."""
    import xarray as xr

    from .trajectory import Trajectory

    try:
        traj = Trajectory.load(path, command=command)
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            attrs = dict(ds.attrs)
    except (OSError, ValueError, KeyError) as exc:
        raise CheckpointError(f"--resume: cannot read {str(path)!r} as a checkpoint ({exc})") \
            from None
    if "run_json" not in attrs:
        raise CheckpointError(f"--resume: {str(path)!r} holds no checkpoint record (run_json)")
    return traj, json.loads(attrs["run_json"]), bool(int(attrs.get("complete", 0)))


def _same_run(path: str | Path, old: dict[str, Any], new: dict[str, Any]) -> None:
    """Refuse to continue a checkpoint written by another run (naming what differs)."""
    if old != new:
        differ = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
        raise CheckpointError(
            f"--resume: {str(path)!r} was written by a different run (differs in: "
            f"{', '.join(differ)}); repeat that run's options or remove the file"
        )


def write_partial(path: str | Path, ds: Any, record: dict[str, Any], complete: bool) -> None:
    """Write the :class:`xarray.Dataset` ``ds`` atomically as a checkpoint of the run ``record``.

    The file carries ``run_json`` (the record) and ``complete`` (0 while the run goes on), as
    the files of :func:`integrate_checkpointed` do; commands with their own output layout
    (``metriplectic landau``, ``metriplectic vlasov``) checkpoint through this and
    :func:`read_partial`.
    """
    from .io import atomic_path

    path = Path(path)
    _remove_stale_temporaries(path)
    ds = ds.copy()
    ds.attrs.update({"run_json": json.dumps(record), "complete": int(complete)})
    if "command" in record:  # which command wrote the file (see metriplectic.load)
        ds.attrs["command"] = record["command"]
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf")


def read_partial(path: str | Path, record: dict[str, Any]) -> tuple[Any, bool]:
    """``(dataset loaded into memory, complete)`` of a checkpoint of the run ``record``.

    Raises :class:`CheckpointError` (one line, naming the file) when the file cannot be read,
    holds no record, or was written by a run with other options.
    """
    import xarray as xr

    try:
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            ds = ds.load()
    except (OSError, ValueError, KeyError) as exc:
        raise CheckpointError(f"--resume: cannot read {str(path)!r} as a checkpoint ({exc})") \
            from None
    if "run_json" not in ds.attrs:
        raise CheckpointError(f"--resume: {str(path)!r} holds no checkpoint record (run_json)")
    _same_run(path, json.loads(ds.attrs["run_json"]), record)
    return ds, bool(int(ds.attrs.get("complete", 0)))


def _merge_stats(parts: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = dict(parts[-1])
    for key in _SUMMED:
        values = [p.get(key) for p in parts]
        if values and all(v is not None for v in values):
            out[key] = np.sum([np.asarray(v) for v in values], axis=0).tolist()
    for key in _MAXED:
        values = [p.get(key) for p in parts if p.get(key) is not None]
        if values:
            out[key] = np.max([np.asarray(v) for v in values], axis=0).tolist()
    for key in ("newton_iterations", "iterations"):  # the means of the whole run, not the last part
        if all(key in p and "steps" in p for p in parts):
            steps = np.sum([np.asarray(p["steps"]) for p in parts])
            traj_count = parts[-1].get("trajectories", 1)
            out[f"{key}_mean"] = float(out[key]) / float(steps * traj_count)
    out["segments"] = len(parts)
    return out


def integrate_checkpointed(
    system: Any,
    z0: Any,
    t_end: float,
    *,
    out: str | Path,
    resume: bool = False,
    t0: float = 0.0,
    method: Any = "dopri8",
    dt: float | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    n_save: int | None = None,
    segment_saves: int | None = None,
    on_segment: Callable[[int, int], None] | None = None,
    integrate_fn: Callable[..., Any] | None = None,
    solver: Any = None,
    command: str | None = None,
    observables: Any = None,
    save_states: bool = True,
    record: dict[str, Any] | None = None,
) -> Any:
    r"""Integrate like :func:`metriplectic.integrate`, checkpointing to ``out`` (``.nc``).

    Parameters beyond those of :func:`~metriplectic.integrate`: ``out``, the NetCDF file;
    ``resume``, continue an incomplete ``out`` written by the same run; ``segment_saves``,
    saved intervals per segment (default: ``n_save/16``, at least 1); ``on_segment(done,
    total)``, a progress callback; ``integrate_fn``, the integrator called per segment
    (default :func:`metriplectic.integrate`; it must accept the same arguments); ``solver``,
    the discrete-gradient scheme's nonlinear solver, passed on (``integrate(solver=...)``);
    ``command``, the command named in the file's ``command`` attribute (default ``simulate``:
    the file is read back by the command that wrote it); ``observables``, ``save_states``:
    passed on (``save_states=False``: the file holds the observables, H and S of every saved
    row and the last state alone, ``final_*``, from which a resumed run continues: O(n) in the
    state, not O(n T)); ``record``, further entries of the run record, what identifies the
    run beyond the system's name, parameters and start (options its functions or a caller's
    flow close over: a resume with another value is refused, naming it). ``method`` may also
    be a configured :class:`~metriplectic.DiscreteGradient` (recorded by its name) or a
    diffrax solver object (recorded by its class name), e.g. with
    ``integrate_fn=functools.partial(integrate, adaptive=False)`` for a fixed step.

    Returns the whole trajectory, as :func:`~metriplectic.integrate` would, with
    ``stats["segments"]`` and, after a resume, ``stats["resumed_from_t"]``.
    """
    from .integrate import DEFAULT_N_SAVE, integrate, largest_divisor
    from .integrators.discrete_gradient import DiscreteGradient
    from .integrators.methods import get_method
    from .io import atomic_path

    integrate_fn = integrate_fn or integrate
    path = Path(out)
    if path.suffix.lower() != ".nc":
        raise ValueError(f"out: checkpoints are NetCDF files (.nc); got {str(path)!r}")
    configured = isinstance(method, DiscreteGradient)
    info = get_method("discrete-gradient" if configured else method) \
        if configured or isinstance(method, str) else None
    name = (method.name if configured else info.name) if info is not None \
        else type(method).__name__
    z0 = system.check_state(z0, "z0")
    t0, t_end = float(t0), float(t_end)
    if info is not None and info.family == "discrete-gradient":
        if dt is None:
            raise ValueError("dt: the discrete-gradient scheme uses a fixed step; give dt")
        n_steps = round((t_end - t0) / dt)
        if n_save is None:
            n_save = largest_divisor(n_steps, DEFAULT_N_SAVE)
    n_save = DEFAULT_N_SAVE if n_save is None else int(n_save)
    if segment_saves is None:
        segment_saves = max(1, math.ceil(n_save / _SEGMENTS))
    record = _run_record(system, z0, t0, t_end, name,
                         {"dt": dt, "rtol": rtol, "atol": atol, "n_save": n_save,
                          "segment_saves": int(segment_saves),
                          **({} if save_states else {"save_states": False}),
                          **(record or {})})
    ts_full = np.linspace(t0, t_end, n_save + 1)
    ts_full[-1] = t_end
    bounds = list(range(0, n_save, int(segment_saves))) + [n_save]

    _remove_stale_temporaries(path)
    pieces: list[Any] = []
    stats_parts: list[dict[str, Any]] = []
    start_index = 0
    state = z0
    resumed_from = None
    if resume and path.exists():
        old, old_record, complete = read_checkpoint(path, command or "simulate")
        _same_run(path, old_record, record)
        if complete:
            return old
        done_rows = old.t.shape[0] - 1
        if done_rows not in bounds:
            raise CheckpointError(f"--resume: {str(path)!r} ends between segments")
        start_index = bounds.index(done_rows)
        pieces.append(old)
        stats_parts.extend(old.stats.get("segment_stats", []))
        state = old.z_final
        resumed_from = float(old.t[-1])

    def write(complete: bool) -> Any:
        traj = _concatenate(pieces, ts_full[: _rows(pieces)], stats_parts)
        if resumed_from is not None:
            traj.stats["resumed_from_t"] = resumed_from
        traj.stats["segment_stats"] = stats_parts
        attrs = {"run_json": json.dumps(record), "complete": int(complete)}
        if command is not None:
            attrs["command"] = command
        ds = traj.to_dataset()
        ds.attrs.update(attrs)
        with atomic_path(path) as tmp:
            ds.to_netcdf(tmp, engine="h5netcdf")
        return traj

    total = len(bounds) - 1
    for k in range(start_index, total):
        a, b = bounds[k], bounds[k + 1]
        extra: dict[str, Any] = {} if solver is None else {"solver": solver}
        if observables is not None:
            extra["observables"] = observables
        if not save_states:
            extra["save_states"] = False
        seg = integrate_fn(system, state, float(ts_full[b]), t0=float(ts_full[a]),
                           method=name if info is not None and not configured else method,
                           dt=dt, rtol=rtol, atol=atol, n_save=b - a, **extra)
        # the segment's first row repeats the last row of the one before
        pieces.append(seg if not pieces else _drop_first(seg))
        stats_parts.append({k2: v for k2, v in seg.stats.items() if k2 != "segment_stats"})
        state = seg.z_final
        traj = write(complete=(k == total - 1))
        if on_segment is not None:
            on_segment(k + 1, total)
    if start_index >= total:  # nothing left (a checkpoint at the very end)
        traj = write(complete=True)
    traj.stats.pop("segment_stats", None)
    return traj


def _remove_stale_temporaries(path: Path) -> None:
    """Temporaries of this file left by a killed writer (``.NAME.*.part``, see io.atomic_path)."""
    parent = path.parent if str(path.parent) else Path(".")
    if parent.is_dir():
        for stale in parent.glob(f".{path.name}.*.part"):
            stale.unlink(missing_ok=True)


def _rows(pieces: list[Any]) -> int:
    return sum(p.t.shape[0] for p in pieces)


def _drop_first(traj: Any) -> Any:
    """``traj`` without its first row (states, H, S and observables)."""
    from dataclasses import replace

    lead = (slice(None),) * (np.ndim(traj.energy) - 1)  # the batch axis, if any
    rows = lead + (slice(1, None),)
    return replace(traj, t=traj.t[1:], z=None if traj.z is None else traj.z[rows],
                   energy=traj.energy[rows], entropy=traj.entropy[rows],
                   observables={k: np.asarray(v)[rows] for k, v in traj.observables.items()})


def _concatenate(pieces: list[Any], ts: np.ndarray, stats_parts: list[dict[str, Any]]) -> Any:
    """The pieces' rows as one trajectory on ``ts``; the end state is the last piece's."""
    from dataclasses import replace

    axis = np.ndim(pieces[0].energy) - 1  # the time axis
    first, last = pieces[0], pieces[-1]
    return replace(
        first,
        t=ts,
        z=None if first.z is None else np.concatenate([p.z for p in pieces], axis=axis),
        energy=np.concatenate([p.energy for p in pieces], axis=-1),
        entropy=np.concatenate([p.entropy for p in pieces], axis=-1),
        observables={k: np.concatenate([np.asarray(p.observables[k]) for p in pieces],
                                       axis=axis) for k in first.observables},
        stats=_merge_stats(stats_parts),
        z_end=last.z_end,
    )
