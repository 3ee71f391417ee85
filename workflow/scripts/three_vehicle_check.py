"""Rule three_vehicle_check: hard three-vehicle runs under every controller variant."""

import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.evaluation.paper_tables import write_csv_atomic  # noqa: E402
from safeinit.sim.scenarios import ScenarioParams  # noqa: E402
from safeinit.core.specs import GridSpec, ScenarioSpec, SimulationSpec, ThreeVehicleCheckSpec  # noqa: E402
from safeinit.studies.three_vehicle import COLUMNS, check_setting  # noqa: E402
from safeinit.reach.value_grid import load_value_grid  # noqa: E402


def main(logger):
    p = snakemake.params
    scenario = ScenarioParams.from_spec(ScenarioSpec.from_params(p.scenario))
    check = ThreeVehicleCheckSpec.from_params(p.check)
    rows = []
    for setting, grid_path in zip(p.settings, snakemake.input.grids):
        grid = load_value_grid(grid_path, expected=GridSpec.from_params(p.grid[setting]))
        logger.info("%s: %d hard three-vehicle runs, %d variants", setting, check.runs,
                    len(check.variants))
        rows += check_setting(setting, grid, SimulationSpec.from_params(p.simulation[setting]),
                              check, p.seed, scenario, threads=snakemake.threads,
                              progress=logger.info)
    write_csv_atomic(pd.DataFrame(rows, columns=list(COLUMNS)), snakemake.output.table)


run_logged(snakemake, "three_vehicle_check", main)
