"""Simulator symmetry check: outcomes of scenes against their rotated and mirrored images.

Draws ``--runs`` training scenes (the data-generation draw, protocol region) per (setting, N)
from the config seed, simulates them and their images under the rotation by one slot, the
rotation by ``N // 2`` slots and the mirror about the x axis (``safeinit.datasets.augmentation``), and
prints per map the fraction of runs whose success, violation count and arrival times agree
(``safeinit.studies.symmetry``), and the grid's mirror asymmetry ``max |V(x, y, psi) - V(x, -y,
-psi)|`` (m) on the finite part of the grid.

    python experiments/symmetry.py [--grids /work/main/results/value_grids] [--runs 2000]
                                  [--sizes 4 5 6] [--settings v6_r4 v5_r5] [--threads 2]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from safeinit.pipeline.config import run_config, validate_config  # noqa: E402
from safeinit.sim.scenarios import ScenarioParams, training_runs  # noqa: E402
from safeinit.core.seeding import seed_sequence  # noqa: E402
from safeinit.sim.simulator import SimulationParams  # noqa: E402
from safeinit.studies.symmetry import outcome_agreement  # noqa: E402
from safeinit.reach.value_grid import load_value_grid  # noqa: E402

# after safeinit, which pins the CPU kernels of numpy and torch before they load
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: seed stage of this check's scenes (apart from the pipeline's stages)
STAGE_SYMMETRY = 91


def mirror_asymmetry(grid) -> float:
    """``max |V(x, y, psi) - V(x, -y, -psi)|`` over grid nodes where both are finite (m); the
    grid is symmetric in x, y about 0 and psi periodic on [-pi, pi) (node -pi maps to itself)."""
    v = np.asarray(grid.values, dtype=float)
    flipped = v[:, ::-1, :]
    flipped = np.concatenate([flipped[:, :, :1], flipped[:, :, :0:-1]], axis=2)
    ok = np.isfinite(v) & np.isfinite(flipped)
    return float(np.abs(v - flipped)[ok].max())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grids", default="/work/main/results/value_grids")
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--sizes", type=int, nargs="+", default=[4, 5, 6])
    ap.add_argument("--settings", nargs="+", default=["v6_r4", "v5_r5"])
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    config = validate_config(run_config({}))
    scenario = ScenarioParams.from_config(config)
    print("setting,N,map,runs,success,violations,arrival,all,p_s_original,p_s_image,"
          "max_arrival_diff_s")
    for setting in args.settings:
        grid = load_value_grid(Path(args.grids) / f"{setting}.npz")
        print(f"# {setting}: grid mirror asymmetry max |V(x,y,psi) - V(x,-y,-psi)| = "
              f"{mirror_asymmetry(grid):.3g} m", flush=True)
        params = SimulationParams.from_config(config, setting)
        for n in args.sizes:
            rng = np.random.default_rng(seed_sequence(config["seed"], STAGE_SYMMETRY, setting, n))
            states, goals = training_runs(rng, n, args.runs, scenario)
            for label, mirrored, k in (("rotate1", False, 1), (f"rotate{n // 2}", False, n // 2),
                                       ("mirror", True, 0)):
                r = outcome_agreement(states, goals, grid, params, mirrored, k, args.threads)
                print(f"{setting},{n},{label},{r['runs']},{r['success']:.4f},{r['violations']:.4f},"
                      f"{r['arrival']:.4f},{r['all']:.4f},{r['success_rate_original']:.4f},"
                      f"{r['success_rate_image']:.4f},{r['max_arrival_difference_s']:.3g}",
                      flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
