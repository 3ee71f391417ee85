"""Rule value_grid: solve the pairwise value function of one setting and save it."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.reach.hj_solver import solve_value_grid  # noqa: E402
from safeinit.core.specs import GridSpec  # noqa: E402
from safeinit.reach.value_grid import save_value_grid  # noqa: E402


def main(logger):
    spec = GridSpec.from_params(snakemake.params.grid)
    logger.info("solving setting %s: %s", snakemake.wildcards.setting, spec)
    grid = solve_value_grid(**spec.solve_kwargs(), threads=snakemake.threads, progress=logger.info)
    grid.metadata["setting"] = snakemake.wildcards.setting
    checksum = save_value_grid(snakemake.output.grid, grid)
    m = grid.metadata
    logger.info("converged: %d steps, %.1f s simulated, residual %.2e, unsafe fraction %.4f, "
                "wall %.1f s, sha256 %s", m["time_steps"], m["simulated_time"],
                m["final_residual"], m["unsafe_fraction"], m["wall_time_s"], checksum[:12])


run_logged(snakemake, "value_grid", main)
