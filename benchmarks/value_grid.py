"""Value-grid solver: cost and accuracy of the default scheme against a high-order reference.

For each setting (v=6, R_c=4 and v=5, R_c=5; domain [-25, 25]^2 x [-pi, pi)) and each grid size
(default 51^3 and 101^3), solves the pairwise value function with the config's default scheme
(ENO2 + TVD-RK2, CFL 0.8, tolerance 1e-3 per 1 s window) and prints wall time, time steps,
simulated time, final residual and unsafe volume fraction (share of nodes with V <= 0).

With ``--reference`` it also solves each setting with WENO5 + TVD-RK3 on a ``--reference-size``
grid (default 101^3) and, for every default solve, reports on the default grid's nodes (the
reference interpolated there, exact at shared nodes):

* ``agree``: share of nodes whose unsafe membership (V <= 0) is the same as the reference's;
* ``agree_near``: the same among nodes near the danger set (reference |V| < 5), where it matters
  (far nodes are trivially safe in both and make ``agree`` look better than it is);
* ``max|dV|_band``: max |V - V_ref| over nodes in the band |V_ref| < 2 (the threshold 1.5 lies
  inside it).

    python benchmarks/value_grid.py [--sizes 51 101] [--reference] [--reference-size 101]
                                    [--settings v6_r4 v5_r5] [--threads 2] [--save-dir DIR]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from safeinit.reach.hj_solver import solve_value_grid  # noqa: E402
from safeinit.reach.value_grid import save_value_grid  # noqa: E402

SETTINGS = {"v6_r4": (6.0, 4.0), "v5_r5": (5.0, 5.0)}
DOMAIN = (-25.0, 25.0)


def solve(setting, n, spatial, temporal, threads, save_dir, verbose):
    speed, radius = SETTINGS[setting]
    progress = (lambda line: print(f"    [{setting} {n}^3 {spatial}] {line}", file=sys.stderr,
                                   flush=True)) if verbose else None
    started = time.perf_counter()
    grid = solve_value_grid(speed, radius, max_turn_rate=1.0, x_range=DOMAIN, y_range=DOMAIN,
                            n_points=(n, n, n), spatial_scheme=spatial, time_scheme=temporal,
                            threads=threads, progress=progress)
    grid.metadata["benchmark_wall_s"] = time.perf_counter() - started
    if save_dir is not None:
        save_value_grid(Path(save_dir) / f"{setting}_{n}_{spatial}_{temporal}.npz", grid)
    return grid


def compare(grid, reference):
    """Agreement of ``grid`` with ``reference`` on ``grid``'s nodes (see the module docstring)."""
    X, Y, P = np.meshgrid(grid.x, grid.y, grid.psi, indexing="ij")
    v_ref, _ = reference.lookup(np.stack([X, Y, P], axis=-1))
    same = (grid.values <= 0.0) == (v_ref <= 0.0)
    near = np.abs(v_ref) < 5.0
    band = np.abs(v_ref) < 2.0
    return {"agree": float(np.mean(same)), "agree_near": float(np.mean(same[near])),
            "max_dv_band": float(np.max(np.abs(grid.values - v_ref)[band]))}


def row(setting, grid, scheme, cmp=None):
    m = grid.metadata
    n = "x".join(str(k) for k in m["n_points"])
    cells = [f"{setting:6s}", f"{n:>11s}", f"{scheme:14s}", f"{m['wall_time_s']:8.1f}",
             f"{m['time_steps']:6d}", f"{m['simulated_time']:6.1f}", f"{m['final_residual']:9.2e}",
             f"{m['unsafe_fraction']:8.5f}"]
    if cmp is None:
        cells += [f"{'-':>8s}", f"{'-':>10s}", f"{'-':>12s}"]
    else:
        cells += [f"{cmp['agree']:8.5f}", f"{cmp['agree_near']:10.5f}",
                  f"{cmp['max_dv_band']:12.3f}"]
    return "  ".join(cells)


HEADER = "  ".join([f"{'setting':6s}", f"{'grid':>11s}", f"{'scheme':14s}", f"{'wall_s':>8s}",
                    f"{'steps':>6s}", f"{'sim_s':>6s}", f"{'residual':>9s}", f"{'unsafe':>8s}",
                    f"{'agree':>8s}", f"{'agree_near':>10s}", f"{'max|dV|_band':>12s}"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[51, 101],
                        help="grid points per axis of the default-scheme solves")
    parser.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS))
    parser.add_argument("--reference", action="store_true",
                        help="also solve WENO5 + TVD-RK3 and compare against it")
    parser.add_argument("--reference-size", type=int, default=101)
    parser.add_argument("--threads", type=int, default=2, help="numba threads of the solver")
    parser.add_argument("--save-dir", default=None, help="save every solved grid here (.npz)")
    parser.add_argument("--verbose", action="store_true", help="print the solver's progress")
    args = parser.parse_args()
    if args.save_dir:
        Path(args.save_dir).mkdir(parents=True, exist_ok=True)

    print(f"value grid benchmark: domain {DOMAIN}^2 x [-pi, pi), threads={args.threads}, "
          f"default eno2 + tvd_rk2 (cfl 0.8, tolerance 1e-3)"
          + (f"; reference weno5 + tvd_rk3 at {args.reference_size}^3" if args.reference else ""),
          flush=True)
    lines = []
    for setting in args.settings:
        reference = None
        if args.reference:
            reference = solve(setting, args.reference_size, "weno5", "tvd_rk3", args.threads,
                              args.save_dir, args.verbose)
            lines.append(row(setting, reference, "weno5+rk3 ref"))
            print(lines[-1], flush=True)
        for n in args.sizes:
            grid = solve(setting, n, "eno2", "tvd_rk2", args.threads, args.save_dir, args.verbose)
            cmp = compare(grid, reference) if reference is not None else None
            lines.append(row(setting, grid, "eno2+rk2", cmp))
            print(lines[-1], flush=True)
    print()
    print(HEADER)
    print("-" * len(HEADER))
    for line in lines:
        print(line)
    print("\nwall_s: solver wall time; steps / sim_s: time steps and simulated seconds to "
          "convergence; residual: max |dV| over the last 1 s window; unsafe: share of nodes with "
          "V <= 0;\nagree: share of nodes with the reference's unsafe membership (agree_near: "
          "among nodes with |V_ref| < 5); max|dV|_band: max |V - V_ref| where |V_ref| < 2 (m).")


if __name__ == "__main__":
    main()
