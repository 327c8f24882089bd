"""Full-size learning runs: the numbers of docs/learning.md, one command each.

    python benchmarks/bench_learn.py anharmonic-bath               # 30 train + 10 test, clean
    python benchmarks/bench_learn.py anharmonic-bath --noise 1e-3  # the same with noise
    python benchmarks/bench_learn.py gas-containers
    python benchmarks/bench_learn.py gas-containers --noise 1e-3
    python benchmarks/bench_learn.py thermoelastic-pendulum      # t in [0, 20], the default span
    python benchmarks/bench_learn.py conduction-chain            # 10 cells, t in [0, 30]
    python benchmarks/bench_learn.py rigid-body-euler            # 6 states, t in [0, 10]
    python benchmarks/bench_learn.py rigid-body-euler --noise 1e-3
    python benchmarks/bench_learn.py gas-containers --finetune-steps 0   # derivative matching only
    python benchmarks/bench_learn.py thermoelastic-pendulum --sensitivity  # no training

``--sensitivity`` trains nothing: it integrates the example's own vector field with its
reversible part ``J grad H`` scaled by ``1 + eps`` (and, separately, its irreversible part by
``1 + 10 eps``) from the first states of 10 trajectories of the data over spans of 5, 10 and 20
and prints the test error that this exactly known, systematic field error alone gives: how
accurate a learned field must be for a given test error over a given span.

Each run generates its data (40 trajectories of 100 samples: 30 to train, of which 4 validate
for early stopping, and 10 held out), trains the metriplectic model and the neural-ODE baseline
of about the same number of weights with the defaults of ``metriplectic learn``, and prints the
metrics of ``metriplectic learn --json`` (plus the measured wall and CPU times) and one row of
the table of docs/learning.md. ``--out DIR`` keeps the model folder with its report and figures.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time


def main() -> None:
    from metriplectic.learn.data import example_data
    from metriplectic.learn.export import save_model
    from metriplectic.learn.report import write_report
    from metriplectic.learn.train import TrainConfig, learn

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("example", help="anharmonic-bath or a zoo example with a flat state")
    p.add_argument("--noise", type=float, default=0.0)
    p.add_argument("--epochs", type=int, default=TrainConfig.epochs)
    p.add_argument("--hidden", type=int, default=TrainConfig.width)
    p.add_argument("--t-end", type=float, default=None, help="default: learn_span(example)")
    p.add_argument("--seed", type=int, default=TrainConfig.seed)
    p.add_argument("--finetune-steps", type=int, default=TrainConfig.finetune_steps)
    p.add_argument("--out", default=None)
    p.add_argument("--sensitivity", action="store_true",
                   help="no training: the test error of the true field with a scaled part")
    a = p.parse_args()
    if a.sensitivity:
        sensitivity(a.example, a.seed)
        return

    t0 = time.perf_counter()
    data = example_data(a.example, n_traj=40, n_t=100, t_end=a.t_end, seed=a.seed,
                        noise=a.noise)
    t_data = time.perf_counter() - t0
    result = learn(data, TrainConfig(epochs=a.epochs, width=a.hidden, seed=a.seed,
                                     test_fraction=0.25, finetune_steps=a.finetune_steps))
    out = a.out or tempfile.mkdtemp(prefix="bench-learn-")
    os.makedirs(out, exist_ok=True)
    save_model(out, result.model, result.baseline, result.hyper)
    write_report(out, result)
    m = dict(result.metrics, example=a.example, noise=a.noise, dim=data.dim,
             t_span=float(data.t[-1] - data.t[0]), data_time_s=t_data, out=out)
    print(json.dumps(m))
    print(f"| {a.example} | {data.dim} | {a.noise:g} | {m['test_error']:.2e} | "
          f"{m['derivative_matching_test_error']:.2e} | "
          f"{m['baseline_test_error']:.2e} | {m['energy_drift']:.1e} | "
          f"{m['entropy_min_increment']:.1e} | {m['degeneracy']['J_grad_S']:.1e} / "
          f"{m['degeneracy']['G_grad_H']:.1e} | {m['epochs']} | {m['wall_time_s']:.0f} s "
          f"({m['cpu_time_s']:.0f} s CPU) |")


def sensitivity(example: str, seed: int) -> None:
    """Test error of the example's own field with J grad H scaled by 1 + eps (G grad S by
    1 + 10 eps), over spans 5, 10, 20 (see the module docstring)."""
    import numpy as np

    from metriplectic.learn.data import example_data
    from metriplectic.learn.train import relative_errors, rollout
    from metriplectic.zoo import get_example

    system, _ = get_example(example).build()
    for span in (5.0, 10.0, 20.0):
        d = example_data(example, n_traj=10, n_t=100, t_end=span, seed=seed)
        for eps in (1e-3, 3e-3, 1e-2):
            def rev(y, e=eps):  # type: ignore[no-untyped-def]
                return (1 + e) * system.hamiltonian_field(y) + system.dissipative_field(y)

            def irr(y, e=eps):  # type: ignore[no-untyped-def]
                return system.hamiltonian_field(y) + (1 + 10 * e) * system.dissipative_field(y)

            e_rev = float(np.mean(relative_errors(rollout(rev, d.z[:, 0], d.t), d.z)))
            e_irr = float(np.mean(relative_errors(rollout(irr, d.z[:, 0], d.t), d.z)))
            print(f"| {example} | {span:g} | {eps:g} | {e_rev:.2e} | {e_irr:.2e} |")


if __name__ == "__main__":
    main()
