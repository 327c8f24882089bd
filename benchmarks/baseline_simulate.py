"""Plain SciPy script a user would write instead of ``metriplectic simulate rigid-body ... --json``.

    python benchmarks/baseline_simulate.py

The servo-motor (inertia 10, 5, 1; gain 0.1; L0 = (0.1, 1, 0.1)) integrated with DOP853 at
rtol = atol = 1e-13 to t = 100, 1001 saved times, energy and entropy along the path, as JSON.
"""

import json
import sys

import numpy as np
from scipy.integrate import solve_ivp

I = np.array([10.0, 5.0, 1.0])
GAIN = 0.1


def field(t, L):
    w = L / I
    return np.cross(L, w) + GAIN * ((w @ w) * L - (L @ w) * w)


ts = np.linspace(0.0, 100.0, 1001)
sol = solve_ivp(field, (0.0, 100.0), [0.1, 1.0, 0.1], method="DOP853", t_eval=ts,
                rtol=1e-13, atol=1e-13)
L = sol.y.T
H = 0.5 * np.sum(L * L / I, axis=1)
S = 0.5 * np.sum(L * L, axis=1)
json.dump({"t": ts.tolist(), "L": L.tolist(), "energy": H.tolist(), "entropy": S.tolist(),
           "steps": int(sol.t.size - 1), "rhs_evaluations": int(sol.nfev)}, sys.stdout)
sys.stdout.write("\n")
