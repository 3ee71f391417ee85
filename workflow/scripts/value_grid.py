"""Rule value_grid: solve the pairwise value function of one setting and save it."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.hj_solver import solve_value_grid  # noqa: E402
from safeinit.value_grid import save_value_grid  # noqa: E402


def main(logger):
    p = snakemake.params.grid
    logger.info("solving setting %s: %s", snakemake.wildcards.setting, p)
    grid = solve_value_grid(
        speed=p["speed"], danger_radius=p["danger_radius"], max_turn_rate=p["max_turn_rate"],
        x_range=p["x_range"], y_range=p["y_range"], n_points=p["n_points"],
        spatial_scheme=p["spatial_scheme"], time_scheme=p["time_scheme"], cfl=p["cfl"],
        tolerance=p["tolerance"], residual_window=p["residual_window"],
        time_limit=p["time_limit"], threads=snakemake.threads, progress=logger.info)
    grid.metadata["setting"] = snakemake.wildcards.setting
    checksum = save_value_grid(snakemake.output.grid, grid)
    m = grid.metadata
    logger.info("converged: %d steps, %.1f s simulated, residual %.2e, unsafe fraction %.4f, "
                "wall %.1f s, sha256 %s", m["time_steps"], m["simulated_time"],
                m["final_residual"], m["unsafe_fraction"], m["wall_time_s"], checksum[:12])


run_logged(snakemake, "value_grid", main)
