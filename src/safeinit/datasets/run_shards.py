"""Training data: simulate shards of labelled runs, write them as Parquet, read them back checked.

A shard is the range ``[start, stop)`` of run indices of one (setting, N). Run ``r`` draws its
scenario from its own generator (:func:`safeinit.core.seeding.run_generator` keyed by
``(seed, STAGE_DATA, setting, N, r)``), so a shard's bytes depend on nothing but its range.
"""

import json
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from safeinit.core.io import DataFileError, atomic_path, sha256_bytes
from safeinit.reach.value_grid import ValueGrid
from safeinit.sim.scenarios import ScenarioParams, training_runs
from safeinit.core.seeding import STAGE_DATA, run_generator, run_seed_value
from safeinit.sim.simulator import SimulationParams, disturbance_run_seeds, simulate

SHARD_FORMAT = 1
_META_KEY = b"safeinit"


@dataclass(frozen=True, eq=False)
class ShardTask:
    """One shard to simulate: runs (or scenes) ``start..stop-1`` of (setting, N).

    ``setting`` (the setting's id), ``n`` (vehicles N), ``start``, ``stop`` (the run or scene
    index range, ``0 <= start < stop``), ``seed`` (the config's seed, the root of every run's
    generator); ``scenario_params`` (how the runs are drawn), ``sim_params`` (the simulator's
    parameters), ``grid`` (the setting's value grid); ``threads``: numba threads of the
    simulation, which never changes a result. :func:`generate_shard` and
    ``datasets.scene_shards.generate_scene_shard`` each take one.
    """

    setting: str
    n: int
    start: int
    stop: int
    seed: int
    scenario_params: ScenarioParams
    sim_params: SimulationParams
    grid: ValueGrid
    threads: int | None = 1


def state_columns(n):
    """Column names of the initial states ``qx_k, qy_k, th_k`` and goals ``gx_k, gy_k``."""
    cols = [f"{name}_{k}" for k in range(n) for name in ("qx", "qy", "th")]
    return cols + [f"{name}_{k}" for k in range(n) for name in ("gx", "gy")]


def draw_training_states(seed, setting, n, start, stop, scenario_params):
    """Initial states ``[R, N, 3]``, goals ``[R, N, 2]`` and seed values ``[R]`` of runs
    ``start..stop-1``, each drawn from its own generator."""
    states = np.empty((stop - start, n, 3))
    goals = np.empty((stop - start, n, 2))
    seeds = np.empty(stop - start, dtype=np.uint64)
    for row, run in enumerate(range(start, stop)):
        rng = run_generator(seed, STAGE_DATA, setting, n, run)
        s, g = training_runs(rng, n, 1, scenario_params)
        states[row], goals[row] = s[0], g[0]
        seeds[row] = run_seed_value(seed, STAGE_DATA, setting, n, run)
    return states, goals, seeds


def shard_table(run_index, seeds, states, goals, result):
    """One row per run: index, seed, label, outcome, initial states, goals, arrival times."""
    n = states.shape[1]
    table = {"run_index": np.asarray(run_index, dtype=np.int64), "seed": seeds,
             "label": result.success.astype(np.int8),
             "violations": result.violations.astype(np.int64),
             "timeout": result.timeout.astype(bool),
             "min_distance": result.min_distance.astype(np.float64)}
    flat = np.concatenate([states.reshape(len(states), -1), goals.reshape(len(goals), -1)], axis=1)
    for col, values in zip(state_columns(n), flat.T):
        table[col] = values
    for k in range(n):
        table[f"arrival_time_{k}"] = result.arrival_time[:, k]
    return pd.DataFrame(table)


def generate_shard(task: ShardTask, *, batch_size=500, progress=None):
    """Simulate runs ``task.start..task.stop-1`` of (setting, N) and return their table.

    Runs go through the batch simulator ``batch_size`` at a time; ``progress``, if given, is
    called with a line of text after each batch.
    """
    setting, n, start, stop, seed = task.setting, task.n, task.start, task.stop, task.seed
    if not 0 <= start < stop:
        raise ValueError(f"shard range must satisfy 0 <= start < stop, got [{start}, {stop})")
    started = time.perf_counter()
    frames = []
    successes = 0
    for lo in range(start, stop, batch_size):
        hi = min(lo + batch_size, stop)
        states, goals, seeds = draw_training_states(seed, setting, n, lo, hi,
                                                    task.scenario_params)
        run_seeds = disturbance_run_seeds(task.sim_params, seed, STAGE_DATA, setting, n,
                                          np.arange(lo, hi))
        result = simulate(states, goals, task.grid, task.sim_params, threads=task.threads,
                          run_seeds=run_seeds)
        frames.append(shard_table(np.arange(lo, hi), seeds, states, goals, result))
        successes += int(result.success.sum())
        if progress is not None:
            done = hi - start
            rate = done / (time.perf_counter() - started)
            progress(f"{setting} N={n}: {done}/{stop - start} runs, success so far "
                     f"{successes / done:.3f}, {rate:.0f} runs/s")
    return pd.concat(frames, ignore_index=True)


def _table_checksum(df):
    return sha256_bytes(pd.util.hash_pandas_object(df, index=False).to_numpy().tobytes()
                        + json.dumps(list(df.columns)).encode())


def write_shard(path, df, metadata):
    """Write a shard atomically as Parquet with its metadata and a checksum of its content."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    meta = dict(metadata, format=SHARD_FORMAT, rows=len(df), checksum_sha256=_table_checksum(df))
    table = pa.Table.from_pandas(df, preserve_index=False)
    table = table.replace_schema_metadata({**(table.schema.metadata or {}),
                                           _META_KEY: json.dumps(meta, sort_keys=True).encode()})
    with atomic_path(path, suffix=".parquet") as tmp:
        pq.write_table(table, tmp)


def read_shard(path, expected=None):
    """Read a shard and check it: readable, checksum intact, metadata as ``expected``.

    Raises :class:`DataFileError` naming the file on a missing, truncated or altered shard.
    """
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
        meta = json.loads(table.schema.metadata[_META_KEY])
    except FileNotFoundError:
        raise DataFileError(f"{path}: shard file not found") from None
    except Exception as exc:
        raise DataFileError(f"{path}: not a readable shard ({type(exc).__name__}: {exc})") from exc
    df = table.to_pandas()
    if len(df) != meta.get("rows") or meta.get("checksum_sha256") != _table_checksum(df):
        raise DataFileError(f"{path}: shard content does not match its checksum (corrupted)")
    for key, want in (expected or {}).items():
        if meta.get(key) != want:
            raise DataFileError(f"{path}: shard metadata {key!r} is {meta.get(key)!r}, expected {want!r}")
    return df, meta


def read_dataset(paths, n):
    """Concatenate checked shards of one (setting, N) in run order; check the columns."""
    frames = []
    for path in paths:
        df, meta = read_shard(path, expected={"n_vehicles": n})
        missing = [c for c in ["label"] + state_columns(n) if c not in df.columns]
        if missing:
            raise DataFileError(f"{path}: shard lacks columns {missing}")
        frames.append(df)
    data = pd.concat(frames, ignore_index=True).sort_values("run_index", kind="stable")
    if data["run_index"].duplicated().any():
        raise DataFileError(f"shards {list(map(str, paths))} overlap in run indices")
    return data.reset_index(drop=True)


def states_and_goals(df, n):
    """``states[R, N, 3]`` and ``goals[R, N, 2]`` from a shard table."""
    cols = state_columns(n)
    flat = df[cols].to_numpy(dtype=np.float64)
    return flat[:, :3 * n].reshape(-1, n, 3), flat[:, 3 * n:].reshape(-1, n, 2)


def labelled_runs(paths, n):
    """``(states[R, N, 3], goals[R, N, 2], labels[R])`` of every run of the shards ``paths`` of
    one (setting, N) (:func:`read_dataset`): the training runs a set network learns from."""
    df = read_dataset(paths, n)
    return (*states_and_goals(df, n), df["label"].to_numpy())
