"""The defaults of ``metriplectic learn --example NAME`` are the settings of docs/learning.md.

The documented numbers come from ``benchmarks/bench_learn.py NAME``, which takes its training
settings from :class:`TrainConfig` and its span from :func:`learn_span`; these tests hold the
command line to the same values, check the data of the 10-state heat chain against the physics
(energy kept, entropy produced), and check the structure of a 10-state model at round-off with
its negative control.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from metriplectic.learn import MetriplecticNet, TrainConfig, to_system
from metriplectic.learn.data import ANHARMONIC_BATH, example_data, learn_span

EPS = np.finfo(float).eps


def _learn_parser():  # type: ignore[no-untyped-def]
    from metriplectic.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if hasattr(a, "choices") and a.choices
               and "learn" in a.choices)
    return sub.choices["learn"]


def test_the_command_defaults_are_the_training_defaults() -> None:
    """Each option of ``learn`` defaults to the field of TrainConfig it sets."""
    args = _learn_parser().parse_args(["--example", "conduction-chain", "--out", "m"])
    fields = {"epochs": "epochs", "patience": "patience", "seed": "seed",
              "test_fraction": "test_fraction", "hidden": "width", "depth": "depth",
              "batch_size": "batch_size", "learning_rate": "learning_rate",
              "finetune_steps": "finetune_steps", "window": "window"}
    config = TrainConfig()
    for option, name in fields.items():
        assert getattr(args, option) == getattr(config, name), option
    # the data of the documented runs: 40 trajectories of 100 samples, 10 % spread, no noise
    assert (args.n_traj, args.n_samples, args.spread, args.noise) == (40, 100, 0.1, 0.0)
    assert args.t_end is None  # -> learn_span(NAME)
    # a change of TrainConfig must show here: the documented run is its defaults
    assert {f.name for f in dataclasses.fields(TrainConfig)} >= set(fields.values())


@pytest.mark.parametrize(("name", "span"), [(ANHARMONIC_BATH, 10.0), ("gas-containers", 10.0),
                                            ("thermoelastic-pendulum", 20.0),
                                            ("conduction-chain", 30.0),
                                            ("rigid-body-euler", 10.0)])
def test_default_spans_are_the_documented_ones(name: str, span: float) -> None:
    assert learn_span(name) == span


def test_an_unknown_example_is_one_line_naming_the_option() -> None:
    with pytest.raises(ValueError, match=r"^--example: .*anharmonic-bath"):
        learn_span("no-such-example")


def test_heat_chain_data_keep_energy_and_produce_entropy() -> None:
    """The 10-cell chain's trajectories (4 of 6 samples over the default span): total energy
    kept to the integrator's tolerance, total entropy rising, the cells' temperatures
    equalising."""
    from metriplectic.zoo import get_example

    data = example_data("conduction-chain", n_traj=4, n_t=6, seed=2)
    assert data.z.shape == (4, 6, 10) and data.t[-1] == pytest.approx(30.0)
    system, _ = get_example("conduction-chain").build()
    H = np.asarray(system.H(jnp.asarray(data.z.reshape(-1, 10)))).reshape(4, 6)
    S = data.z.sum(axis=-1)
    assert np.max(np.abs(H - H[:, :1]) / np.abs(H[:, :1])) < 1e-8
    assert np.all(np.diff(S, axis=1) > 0)
    spread = data.z.std(axis=-1)  # c = 1: S_i = ln T_i, so this is the spread of ln T
    assert np.all(spread[:, -1] < 0.2 * spread[:, 0])


def test_rigid_body_euler_data_keep_energy_produce_entropy_and_stay_in_the_chart() -> None:
    """The servo rigid body's trajectories in Euler angles (4 of 6 samples over the default
    span, the second documented example): H kept to the integrator's tolerance, the servo's
    S = L^2/2 rising, and every state far from the chart's gimbal lock (sin chi1 = 0)."""
    from metriplectic.zoo import get_example

    data = example_data("rigid-body-euler", n_traj=4, n_t=6, seed=2)
    assert data.z.shape == (4, 6, 6) and data.t[-1] == pytest.approx(10.0)
    system, _ = get_example("rigid-body-euler").build()
    flat = jnp.asarray(data.z.reshape(-1, 6))
    H = np.asarray(system.H(flat)).reshape(4, 6)
    S = np.asarray(system.S(flat)).reshape(4, 6)
    assert np.max(np.abs(H - H[:, :1]) / np.abs(H[:, :1])) < 1e-8
    assert np.all(np.diff(S, axis=1) > 0)
    assert np.min(np.abs(np.sin(data.z[..., 0]))) > 0.5


def _ten_state_model(project: bool = True) -> MetriplecticNet:
    """A 10-state model (the size of the chain and of the pendulum) with random full-size last
    layers (not the small initial ones); ``project=False`` skips P_H."""
    import equinox as eqx

    rng = np.random.default_rng(10)
    model = MetriplecticNet(10, 8, 2, key=jax.random.PRNGKey(4), shift=rng.normal(size=10),
                            scale=rng.uniform(0.2, 2.0, 10), rate=0.7,
                            entropy_direction=rng.normal(size=10), project=project)
    for part in ("skew", "factor"):
        shape = getattr(model, part).layers[-1].weight.shape
        model = eqx.tree_at(lambda m, p=part: getattr(m, p).layers[-1].weight, model,
                            jnp.asarray(rng.normal(size=shape)))
    return model


@pytest.fixture(scope="module")
def states() -> jax.Array:
    return jnp.asarray(np.random.default_rng(1).normal(size=(6, 10)))


def _rel(T: np.ndarray, w: np.ndarray) -> float:
    return float(np.max(np.abs(T @ w) / np.sqrt((T**2) @ (w**2))))


def test_a_ten_state_model_is_metriplectic_at_round_off(states: jax.Array) -> None:
    system, z = to_system(_ten_state_model()), states
    J, G = np.asarray(system.J(z)), np.asarray(system.G(z))
    gS, gH = np.asarray(system.grad_S(z)), np.asarray(system.grad_H(z))
    for k in range(len(z)):
        assert np.max(np.abs(J[k] + J[k].T)) <= 4 * EPS * np.max(np.abs(J[k]))
        assert np.max(np.abs(G[k] - G[k].T)) <= 4 * EPS * np.max(np.abs(G[k]))
        lam = np.linalg.eigvalsh(G[k])
        assert lam.min() >= -1e-13 * lam.max()
        assert _rel(J[k], gS[k]) < 64 * EPS
        assert _rel(G[k], gH[k]) < 64 * EPS


def test_without_the_projection_a_ten_state_metric_breaks_energy(states: jax.Array) -> None:
    """Negative control: the same weights with P_H skipped give G grad H of order one."""
    broken, z = to_system(_ten_state_model(project=False)), states
    G, gH = np.asarray(broken.G(z)), np.asarray(broken.grad_H(z))
    assert min(_rel(G[k], gH[k]) for k in range(len(z))) > 1e-3
