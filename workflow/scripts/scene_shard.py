"""Rule scene_shard: draw one shard of scenes as the evaluation does, simulate every candidate."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged, simulation_setup  # noqa: E402

from safeinit.datasets.run_shards import ShardTask  # noqa: E402
from safeinit.datasets.scene_shards import generate_scene_shard, write_scene_shard  # noqa: E402


def main(logger):
    w, p = snakemake.wildcards, snakemake.params
    n, (start, stop) = int(w.n), p.scenes
    grid, sim, scenario = simulation_setup(snakemake)
    logger.info("scene shard %s of %s N=%d: scenes [%d, %d) x %d candidates", w.shard, w.setting,
                n, start, stop, p.n_candidates)
    task = ShardTask(w.setting, n, start, stop, p.seed, scenario, sim, grid,
                     threads=snakemake.threads)
    arrays = generate_scene_shard(task, int(p.n_candidates), progress=logger.info)
    write_scene_shard(snakemake.output.shard, arrays, {
        "setting": w.setting, "n_vehicles": n, "start": start, "stop": stop, "seed": p.seed})


run_logged(snakemake, "scene_shard", main)
