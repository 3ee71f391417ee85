"""Rule robust_score: every selector on every robust cell of one (level, setting)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged, simulation_setup  # noqa: E402

from safeinit.core.io import write_json_atomic  # noqa: E402
from safeinit.core.specs import SimulationSpec  # noqa: E402
from safeinit.evaluation.robust_tables import NOMINAL_SUFFIX, RobustWorld, score_level  # noqa: E402
from safeinit.selection.registry import SelectorContext, fitted_selector  # noqa: E402
from safeinit.sim.simulator import SimulationParams  # noqa: E402


def main(logger):
    w, p, files = snakemake.wildcards, snakemake.params, snakemake.input
    grid, level_sim, _ = simulation_setup(snakemake)
    nominal_sim = SimulationParams.from_spec(SimulationSpec.from_params(p.nominal_simulation))
    selectors = {}
    for n in p.n_vehicles:
        context = SelectorContext(n=n, random_state=0, training={}, selectors=p.selectors,
                                  features=p.features, grid=grid)
        selectors[n] = {}
        for name in p.robust["learned"]:  # trained in the level's world, then the nominal one
            for label, prefix in ((name, ""), (name + NOMINAL_SUFFIX, "nominal_")):
                selectors[n][label] = fitted_selector(
                    name, context, model_path=files.get(f"{prefix}{name}_N{n}"),
                    report_path=files.get(f"{prefix}{name}_N{n}_report"))
    cell_paths = {(n, f): files[f"cell_N{n}_f{f}"] for n in p.n_vehicles for f in range(n)}
    world = RobustWorld(w.level, w.setting, grid, nominal_sim, level_sim)
    rows, times, grids = score_level(world, cell_paths, selectors, p.robust, p.confidence,
                                     progress=logger.info)
    write_json_atomic(snakemake.output.scores, {"rows": rows, "times": times, "grids": grids})


run_logged(snakemake, "robust_score", main)
