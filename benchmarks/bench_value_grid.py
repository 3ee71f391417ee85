"""Value-grid solver: solve time of the default scheme, and its accuracy against a high-order reference.

For each setting (v6_r4: v = 6 m/s, R_c = 4 m; v5_r5: v = 5, R_c = 5; domain [-25, 25]^2 x
[-pi, pi)) and each grid size (default 51^3 and 101^3), one case solves the pairwise value
function with the config's default scheme (ENO2 + TVD-RK2, CFL 0.8, tolerance 1e-3 per 1 s
window) on ``threads`` numba threads (unit: nodes, the grid's n^3 points; the warm-up solves an
11^3 grid, which compiles the same kernels). Figures: time steps and simulated seconds to
convergence, the final residual (max |dV| over the last 1 s window, m) and the unsafe fraction
(share of nodes with V <= 0).

With ``reference`` a case first solves each setting with WENO5 + TVD-RK3 on a
``reference_size``^3 grid, and every default solve of that setting also reports, on its own
nodes (the reference interpolated there, exact at shared nodes):

* ``agree``: share of nodes whose unsafe membership (V <= 0) is the reference's;
* ``agree_near``: the same among nodes near the danger set (reference |V| < 5 m), where it
  matters (far nodes are trivially safe in both and make ``agree`` look better than it is);
* ``max_dv_band``: max |V - V_ref| (m) over nodes in the band |V_ref| < 2 m (the threshold 1.5
  lies inside it).

``reference_dir`` (a folder of solved grids ``<setting>.npz``, e.g. a finished run's
``value_grids/``, the pipeline's 101^3 default-scheme grids) is the reference instead of a solve:
``python benchmarks/run.py value_grid --repeat 1 --set value_grid.sizes=[9,13,21,26,31,41]
--set value_grid.reference_dir=results/value_grids`` measures how the coarse grids of the grid
spacing bound (``safeinit.pipeline.config``, docs/method.md section 2) agree with it.

``save_dir`` keeps every solved grid (``<setting>_<n>_<spatial>_<temporal>.npz``).
"""

from __future__ import annotations

from pathlib import Path

from safeinit.core.specs import SolverOptions
from safeinit.reach.hj_solver import solve_value_grid
from safeinit.reach.value_grid import load_value_grid, save_value_grid

from _common import SETTINGS, Case, Workload

# after safeinit, which pins the CPU kernels of numpy and torch before they load
import numpy as np

DOMAIN = (-25.0, 25.0)
PARAMETERS = {"settings": ["v6_r4", "v5_r5"], "sizes": [51, 101], "reference": False,
              "reference_size": 101, "reference_dir": None, "threads": 2, "save_dir": None}
QUICK = {"settings": ["v6_r4"], "sizes": [31]}
WARM_UP_POINTS = 11
#: solves at or above this many points per axis take about a minute: timed once
LONG_SOLVE_POINTS = 81

#: the reference grid of each setting, kept by its case for the default solves after it
_references: dict[str, object] = {}


def solver(setting, n, spatial, temporal, threads):
    """The solve of ``setting`` on an ``n``^3 grid with this scheme, as a callable."""
    speed, radius = SETTINGS[setting]

    def solve():
        options = SolverOptions(x_range=DOMAIN, y_range=DOMAIN, n_points=(n, n, n),
                                spatial_scheme=spatial, time_scheme=temporal)
        return solve_value_grid(speed, radius, max_turn_rate=1.0, options=options,
                                threads=threads)
    return solve


def compare(grid, reference) -> dict[str, float]:
    """Agreement of ``grid`` with ``reference`` on ``grid``'s nodes (see the module docstring)."""
    X, Y, P = np.meshgrid(grid.x, grid.y, grid.psi, indexing="ij")
    v_ref, _ = reference.lookup(np.stack([X, Y, P], axis=-1))
    same = (grid.values <= 0.0) == (v_ref <= 0.0)
    near, band = np.abs(v_ref) < 5.0, np.abs(v_ref) < 2.0
    return {"agree": float(np.mean(same)), "agree_near": float(np.mean(same[near])),
            "max_dv_band": float(np.max(np.abs(grid.values - v_ref)[band]))}


def cases(params: dict) -> list[Case]:
    unknown = set(params["settings"]) - set(SETTINGS)
    if unknown:
        raise ValueError(f"value_grid: unknown settings {sorted(unknown)} ({', '.join(SETTINGS)})")

    def case(setting, n, spatial, temporal, is_reference):
        def figures(grid):
            m = grid.metadata
            found = {"time_steps": m["time_steps"], "simulated_s": m["simulated_time"],
                     "residual": m["final_residual"], "unsafe_fraction": m["unsafe_fraction"]}
            if is_reference:
                _references[setting] = grid
            elif setting in _references:
                found.update(compare(grid, _references[setting]))
            if params["save_dir"]:
                save_value_grid(Path(params["save_dir"]) / f"{setting}_{n}_{spatial}_{temporal}.npz",
                                grid)
            return found

        def prepare():
            return Workload(call=solver(setting, n, spatial, temporal, params["threads"]),
                            units={"nodes": n ** 3},
                            warm_up=solver(setting, WARM_UP_POINTS, spatial, temporal,
                                           params["threads"]),
                            figures=figures)

        name = f"{setting}/{n}^3/{spatial}_{temporal}" + ("_reference" if is_reference else "")
        config = {"setting": setting, "n_points": n, "spatial_scheme": spatial,
                  "time_scheme": temporal, "threads": params["threads"], "domain": list(DOMAIN),
                  "cfl": 0.8, "tolerance": 1e-3}
        return Case(name, "nodes", config, prepare,
                    max_repeat=1 if n >= LONG_SOLVE_POINTS else None)

    found = []
    for setting in params["settings"]:
        if params["reference_dir"]:
            _references[setting] = load_value_grid(Path(params["reference_dir"]) / f"{setting}.npz")
            if tuple(_references[setting].metadata["x_range"]) != DOMAIN:
                raise ValueError(f"value_grid: the reference grid of {setting} is not on {DOMAIN}")
        elif params["reference"]:
            found.append(case(setting, params["reference_size"], "weno5", "tvd_rk3", True))
        found += [case(setting, n, "eno2", "tvd_rk2", False) for n in params["sizes"]]
    return found
