"""Second calls: ``integrate`` again on the same system with another tolerance, step or end time.

    python benchmarks/bench_recompile.py [--repeat 3]

In one process, with the compiled-program cache on disk turned off (``set_enabled(False)``, so
the first call really compiles): the servo-motor rigid body (I = (10, 5, 1), gain 0.1,
L0 = (0.1, 1, 0.1)) with

* dopri8: first ``integrate(system, L0, 100.0, n_save=1000)`` (rtol = atol = 1e-13), then
  ``integrate(system, L0, 80.0, n_save=800, rtol=1e-10, atol=1e-12)``;
* the discrete gradient: first ``dt=0.01`` to t = 100 (10^4 steps), then ``dt=0.02`` to t = 80
  (4000 steps), ``n_save`` its default (1000) both times.

"second call, compiled anew" is the same second call with the in-process programs dropped: what
it cost when the tolerance, the number of steps or the stride were part of the program.
Medians of ``--repeat`` for the second calls; ratio = second call / first call, same run.
"""

from __future__ import annotations

import argparse
import statistics
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    from metriplectic import _cache
    from metriplectic.integrate import integrate
    from metriplectic.zoo.rigid_body import rigid_body

    _cache.set_enabled(False)
    system = rigid_body((10.0, 5.0, 1.0), 0.1)
    L0 = (0.1, 1.0, 0.1)
    cases = {
        "dopri8": (dict(t_end=100.0, n_save=1000),
                   dict(t_end=80.0, n_save=800, rtol=1e-10, atol=1e-12)),
        "discrete-gradient": (dict(t_end=100.0, method="discrete-gradient", dt=0.01),
                              dict(t_end=80.0, method="discrete-gradient", dt=0.02)),
    }

    def timed(kw: dict) -> tuple[float, object]:
        t0 = time.perf_counter()
        traj = integrate(system, L0, **kw)
        return time.perf_counter() - t0, traj

    # the imports and the small programs every first call shares, out of the measurement
    integrate(system, L0, 1.0, method="tsit5", n_save=1)
    print(f"{'method':<18} {'first call':>11} {'second call':>12} {'compiled anew':>14} "
          f"{'ratio':>8}")
    for name, (first_kw, second_kw) in cases.items():
        first, traj1 = timed(first_kw)
        second = statistics.median(timed(second_kw)[0] for _ in range(args.repeat))
        traj2 = timed(second_kw)[1]
        _cache._memory.clear()  # the old behaviour: a new tolerance or step count recompiled
        anew = timed(second_kw)[0]
        print(f"{name:<18} {first:9.2f} s {second:10.3f} s {anew:12.2f} s "
              f"{second / first:8.4f}   steps {traj1.stats['steps']} then "
              f"{traj2.stats['steps']}")
    print("ratio = second call / first call (medians of the second calls, same run)")


if __name__ == "__main__":
    main()
