"""Rule robust_three_vehicle_check: the three-vehicle check per disturbance level, on the nominal
and the robust value grid (safeinit.studies.three_vehicle.check_levels)."""

import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.core.specs import GridSpec, ScenarioSpec, SimulationSpec, ThreeVehicleCheckSpec  # noqa: E402
from safeinit.evaluation.paper_tables import write_csv_atomic  # noqa: E402
from safeinit.reach.value_grid import load_value_grid  # noqa: E402
from safeinit.sim.scenarios import ScenarioParams  # noqa: E402
from safeinit.studies.three_vehicle import COLUMNS, check_levels  # noqa: E402


def main(logger):
    p, files = snakemake.params, snakemake.input
    scenario = ScenarioParams.from_spec(ScenarioSpec.from_params(p.scenario))
    check = ThreeVehicleCheckSpec.from_params(p.check)
    rows = []
    for k, setting in enumerate(p.settings):
        grids = {"nominal": load_value_grid(files.grids[k],
                                            expected=GridSpec.from_params(p.grid[setting])),
                 "robust": load_value_grid(files.robust_grids[k],
                                           expected=GridSpec.from_params(p.robust_grid[setting]))}
        worlds = {lv: SimulationSpec.from_params(p.level_simulation[setting][lv])
                  for lv in p.levels}
        logger.info("%s: %d hard three-vehicle runs per level %s and grid", setting, check.runs,
                    list(worlds))
        rows += check_levels(setting, grids, worlds, check, p.seed, scenario,
                             threads=snakemake.threads, progress=logger.info)
    write_csv_atomic(pd.DataFrame(rows, columns=["level", "grid", *COLUMNS]),
                     snakemake.output.table)


run_logged(snakemake, "robust_three_vehicle_check", main)
