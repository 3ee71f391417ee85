"""Rule data_shard: simulate one shard of labelled runs and write it as Parquet."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged, simulation_setup  # noqa: E402

from safeinit.datasets.run_shards import ShardTask, generate_shard, write_shard  # noqa: E402


def main(logger):
    w, p = snakemake.wildcards, snakemake.params
    n, (start, stop) = int(w.n), p.runs
    grid, sim, scenario = simulation_setup(snakemake)
    logger.info("shard %s of %s N=%d: runs [%d, %d)", w.shard, w.setting, n, start, stop)
    task = ShardTask(w.setting, n, start, stop, p.seed, scenario, sim, grid,
                     threads=snakemake.threads)
    df = generate_shard(task, progress=logger.info)
    write_shard(snakemake.output.shard, df, {
        "setting": w.setting, "n_vehicles": n, "start": start, "stop": stop, "seed": p.seed})
    logger.info("wrote %d runs, success rate %.3f", len(df), df["label"].mean())


run_logged(snakemake, "data_shard", main)
