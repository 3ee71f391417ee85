"""Rule data_shard: simulate one shard of labelled runs and write it as Parquet."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.datasets import generate_shard, simulation_config, write_shard  # noqa: E402
from safeinit.scenarios import ScenarioParams  # noqa: E402
from safeinit.simulator import SimulationParams  # noqa: E402
from safeinit.value_grid import load_value_grid  # noqa: E402


def main(logger):
    w, p = snakemake.wildcards, snakemake.params
    n, (start, stop) = int(w.n), p.runs
    g = p.grid
    grid = load_value_grid(snakemake.input.grid, expected={
        "speed": g["speed"], "danger_radius": g["danger_radius"], "n_points": g["n_points"]})
    sim = SimulationParams.from_config(simulation_config(p.simulation, w.setting), w.setting)
    scenario = ScenarioParams.from_config({"scenario": p.scenario, "candidates": p.scenario})
    logger.info("shard %s of %s N=%d: runs [%d, %d)", w.shard, w.setting, n, start, stop)
    df = generate_shard(w.setting, n, start, stop, p.seed, scenario, sim, grid,
                        threads=snakemake.threads, progress=logger.info)
    write_shard(snakemake.output.shard, df, {
        "setting": w.setting, "n_vehicles": n, "start": start, "stop": stop, "seed": p.seed})
    logger.info("wrote %d runs, success rate %.3f", len(df), df["label"].mean())


run_logged(snakemake, "data_shard", main)
