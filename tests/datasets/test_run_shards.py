"""Data shards: content independent of sharding and threads, unique seeds, checked on read."""

import numpy as np
import pytest

from safeinit.datasets.run_shards import (ShardTask, draw_training_states, generate_shard, read_dataset, read_shard,
                               states_and_goals, write_shard)
from safeinit.core.io import DataFileError
from safeinit.sim.scenarios import ScenarioParams
from safeinit.sim.simulator import SimulationParams

N = 4
SEED = 11


@pytest.fixture(scope="module")
def sim():
    return SimulationParams(speed=6.0, danger_radius=4.0)


def _shard(grid, sim, start, stop, threads=1, batch_size=500):
    task = ShardTask("v6_r4", N, start, stop, SEED, ScenarioParams(), sim, grid, threads=threads)
    return generate_shard(task, batch_size=batch_size)


def test_shard_alone_and_among_several_is_byte_identical(small_value_grid, sim, tmp_path):
    meta = {"setting": "v6_r4", "n_vehicles": N, "seed": SEED}
    alone = _shard(small_value_grid, sim, 10, 20, threads=1)
    write_shard(tmp_path / "alone.parquet", alone, dict(meta, start=10, stop=20))
    # the same range inside a run of three shards, computed with two threads in one batch
    for k, (lo, hi) in enumerate([(0, 10), (10, 20), (20, 30)]):
        df = _shard(small_value_grid, sim, lo, hi, threads=2, batch_size=3)
        write_shard(tmp_path / f"several{k}.parquet", df, dict(meta, start=lo, stop=hi))
    assert (tmp_path / "alone.parquet").read_bytes() == (tmp_path / "several1.parquet").read_bytes()
    merged = read_dataset([tmp_path / f"several{k}.parquet" for k in range(3)], N)
    assert list(merged["run_index"]) == list(range(30))
    states, goals = states_and_goals(merged, N)
    assert states.shape == (30, N, 3) and goals.shape == (30, N, 2)


def test_shards_never_share_a_seed():
    params = ScenarioParams()
    _, _, seeds_a = draw_training_states(SEED, "v6_r4", N, 0, 200, params)
    _, _, seeds_b = draw_training_states(SEED, "v6_r4", N, 200, 400, params)
    _, _, seeds_other = draw_training_states(SEED, "v5_r5", N, 0, 200, params)
    all_seeds = np.concatenate([seeds_a, seeds_b, seeds_other])
    assert len(np.unique(all_seeds)) == len(all_seeds)
    states_a, _, _ = draw_training_states(SEED, "v6_r4", N, 0, 200, params)
    states_other, _, _ = draw_training_states(SEED, "v5_r5", N, 0, 200, params)
    assert not np.allclose(states_a, states_other)


def test_truncated_or_altered_shard_is_rejected_naming_the_file(small_value_grid, sim, tmp_path):
    df = _shard(small_value_grid, sim, 0, 6)
    path = tmp_path / "shard000.parquet"
    write_shard(path, df, {"setting": "v6_r4", "n_vehicles": N, "start": 0, "stop": 6, "seed": SEED})
    read_shard(path)
    data = path.read_bytes()
    truncated = tmp_path / "truncated.parquet"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(DataFileError, match="truncated.parquet"):
        read_shard(truncated)
    with pytest.raises(DataFileError, match="missing.parquet: shard file not found"):
        read_shard(tmp_path / "missing.parquet")
    altered = df.copy()
    altered.loc[0, "label"] = 1 - altered.loc[0, "label"]
    write_shard(tmp_path / "altered.parquet", df, {"n_vehicles": N})
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pq.read_table(tmp_path / "altered.parquet")
    forged = pa.Table.from_pandas(altered, preserve_index=False).replace_schema_metadata(table.schema.metadata)
    pq.write_table(forged, tmp_path / "altered.parquet")
    with pytest.raises(DataFileError, match="altered.parquet: shard content does not match its checksum"):
        read_shard(tmp_path / "altered.parquet")
    with pytest.raises(DataFileError, match="n_vehicles"):
        read_shard(path, expected={"n_vehicles": 5})


def test_labels_are_success_of_every_vehicle_without_violation(small_value_grid, sim):
    df = _shard(small_value_grid, sim, 0, 40)
    arrived = df[[f"arrival_time_{k}" for k in range(N)]].notna().all(axis=1)
    assert ((df["label"] == 1) == (arrived & (df["violations"] == 0))).all()
    assert 0 < df["label"].mean() < 1
