"""Scene-grouped training data of the selectors: one scene, ``L`` candidates, every one simulated.

``docs/method.md`` ("Selectors", "Scene data"). The real task of a selector is to rank the
candidates of one run, so its best training data are runs drawn exactly as the evaluation draws
them (:func:`safeinit.evaluation.cells.draw_cell`, under ``scenario.protocol``): the original starts and
goals of a scenario, ``N_fixed`` fixed vehicles, ``L = evaluation.n_candidates`` candidate start
sets in the box, each simulated with the configured controller and labelled by its success and
violations. One such run is a *scene*.

Scene ``s`` of (setting, N) draws everything from its own generator
(:func:`safeinit.core.seeding.run_generator` keyed ``(seed, STAGE_SCENES, setting, N, s)``), in the
order: the scenario (:func:`~safeinit.sim.scenarios.draw_scenarios`), ``N_fixed`` uniform on
``0..N-1`` (the evaluation's cells weigh every ``N_fixed`` of ``0..N-1`` equally), then the fixed
mask and the candidates (:func:`~safeinit.sim.scenarios.draw_candidates`). A shard is a range of
scene indices, so its content never depends on the shard count or the cores.

A shard file (``.npz``, :func:`safeinit.core.io.write_npz_atomic`, checksummed) holds
``scene_index[S]``, ``n_fixed[S]``, ``goals[S, N, 2]``, ``fixed_mask[S, N]``,
``candidates[S, L, N, 3]``, ``success[S, L]`` (bool), ``violations[S, L]`` (int) and
``meta`` (JSON: setting, N, start, stop, seed, format).
"""

from __future__ import annotations

import json

import numpy as np

from safeinit.core.io import DataFileError, read_npz, write_npz_atomic
from safeinit.datasets.run_shards import ShardTask
from safeinit.sim.scenarios import draw_candidates, draw_scenarios
from safeinit.core.seeding import STAGE_SCENES, run_generator
from safeinit.sim.simulator import disturbance_run_seeds, simulate

SCENE_FORMAT = "safeinit-scenes/1"
SCENE_ARRAYS = ("scene_index", "n_fixed", "goals", "fixed_mask", "candidates", "success",
                "violations")


def draw_scenes(seed, setting, n, start, stop, n_candidates, scenario_params):
    """Scenes ``start..stop-1``: ``(n_fixed[S], goals[S, N, 2], fixed_mask[S, N],
    candidates[S, L, N, 3])``, each scene from its own generator (module docstring)."""
    if not 0 <= start < stop:
        raise ValueError(f"scene range must satisfy 0 <= start < stop, got [{start}, {stop})")
    count = stop - start
    n_fixed = np.empty(count, dtype=np.int64)
    goals = np.empty((count, n, 2))
    fixed = np.empty((count, n), dtype=bool)
    candidates = np.empty((count, n_candidates, n, 3))
    for row, s in enumerate(range(start, stop)):
        rng = run_generator(seed, STAGE_SCENES, setting, n, s)
        scenario = draw_scenarios(rng, n, 1, scenario_params)
        n_fixed[row] = rng.integers(0, n)
        cand, mask = draw_candidates(rng, scenario.original_states, n_candidates,
                                     int(n_fixed[row]), scenario_params,
                                     slot_states=scenario.slot_states)
        goals[row], fixed[row], candidates[row] = scenario.goals[0], mask[0], cand[0]
    return n_fixed, goals, fixed, candidates


def generate_scene_shard(task: ShardTask, n_candidates, *, batch_scenes=500,
                         progress=None) -> dict:
    """Draw and simulate scenes ``task.start..task.stop-1`` of (setting, N), ``n_candidates``
    (L) candidates each, ``batch_scenes`` scenes per simulation; the arrays of a shard file.
    ``progress``, if given, is called with a line of text after each batch."""
    setting, n, start, stop, seed = task.setting, task.n, task.start, task.stop, task.seed
    parts = []
    for lo in range(start, stop, batch_scenes):
        hi = min(lo + batch_scenes, stop)
        n_fixed, goals, fixed, candidates = draw_scenes(seed, setting, n, lo, hi, n_candidates,
                                                        task.scenario_params)
        count = hi - lo
        rep = np.ascontiguousarray(np.broadcast_to(goals[:, None], (count, n_candidates, n, 2))
                                   .reshape(-1, n, 2))
        run_seeds = disturbance_run_seeds(task.sim_params, seed, STAGE_SCENES, setting, n,
                                          np.arange(lo, hi), per_run=n_candidates)
        result = simulate(np.ascontiguousarray(candidates.reshape(-1, n, 3)), rep, task.grid,
                          task.sim_params, threads=task.threads, run_seeds=run_seeds)
        parts.append({"scene_index": np.arange(lo, hi, dtype=np.int64), "n_fixed": n_fixed,
                      "goals": goals, "fixed_mask": fixed, "candidates": candidates,
                      "success": result.success.reshape(count, n_candidates).astype(bool),
                      "violations": result.violations.reshape(count, n_candidates)
                      .astype(np.int64)})
        if progress is not None:
            done = np.concatenate([p["success"] for p in parts])
            progress(f"{setting} N={n}: {hi - start}/{stop - start} scenes, candidate success "
                     f"{done.mean():.3f}, scenes with a success {done.any(axis=1).mean():.3f}")
    return {k: np.concatenate([p[k] for p in parts]) for k in SCENE_ARRAYS}


def write_scene_shard(path, arrays, metadata) -> None:
    """Write a scene shard atomically with its metadata (JSON in the array ``meta``)."""
    meta = dict(metadata, format=SCENE_FORMAT, scenes=int(len(arrays["scene_index"])))
    write_npz_atomic(path, {**{k: arrays[k] for k in SCENE_ARRAYS},
                            "meta": np.array(json.dumps(meta, sort_keys=True))})


def read_scene_shard(path, expected=None) -> tuple[dict, dict]:
    """``(arrays, meta)`` of a scene shard, checksum and metadata checked (``expected``)."""
    arrays = read_npz(path)
    missing = [k for k in SCENE_ARRAYS + ("meta",) if k not in arrays]
    if missing:
        raise DataFileError(f"{path}: scene shard lacks arrays {missing}")
    meta = json.loads(str(arrays.pop("meta")))
    if meta.get("format") != SCENE_FORMAT:
        raise DataFileError(f"{path}: not a {SCENE_FORMAT} file (format {meta.get('format')!r})")
    for key, want in (expected or {}).items():
        if meta.get(key) != want:
            raise DataFileError(f"{path}: scene shard metadata {key!r} is {meta.get(key)!r}, "
                                f"expected {want!r}")
    return arrays, meta


def read_scenes(paths, n) -> dict:
    """The scenes of several shards of one N, concatenated in scene order; overlaps refused."""
    parts = [read_scene_shard(p, expected={"n_vehicles": int(n)})[0] for p in paths]
    if not parts:
        raise DataFileError("no scene shards given")
    out = {k: np.concatenate([p[k] for p in parts]) for k in SCENE_ARRAYS}
    order = np.argsort(out["scene_index"], kind="stable")
    out = {k: v[order] for k, v in out.items()}
    if np.any(np.diff(out["scene_index"]) == 0):
        raise DataFileError(f"scene shards {list(map(str, paths))} overlap in scene indices")
    return out


def scene_rows(scenes) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every candidate a row: ``(states[S L, N, 3], goals[S L, N, 2], labels[S L],
    groups[S L])`` with ``groups`` the scene index of each row."""
    cand = np.asarray(scenes["candidates"], dtype=float)
    s, n_cand, n = cand.shape[:3]
    goals = np.broadcast_to(np.asarray(scenes["goals"], dtype=float)[:, None], (s, n_cand, n, 2))
    groups = np.repeat(np.asarray(scenes["scene_index"], dtype=np.int64), n_cand)
    return (cand.reshape(-1, n, 3), np.ascontiguousarray(goals.reshape(-1, n, 2)),
            np.asarray(scenes["success"]).reshape(-1).astype(np.int64), groups)


def within_scene_metrics(scores, success) -> dict:
    """Ranking quality on scenes ``scores[S, L]``, ``success[S, L]``: ``top1_success`` (share of
    scenes whose highest-scoring candidate, ties to the lowest index, succeeds), the
    expected-random and oracle shares, ``top1_gap_closed`` (the share of the random -> oracle
    gap), and ``within_scene_auc`` (mean over scenes with both outcomes of the probability that a
    successful candidate outscores a failed one, ties count half)."""
    scores = np.asarray(scores, dtype=float)
    success = np.asarray(success, dtype=bool)
    top = np.argmax(scores, axis=1)
    top1 = float(success[np.arange(len(top)), top].mean())
    expected = float(success.mean())
    oracle = float(success.any(axis=1).mean())
    mixed = success.any(axis=1) & ~success.all(axis=1)
    aucs = []
    for sc, ok in zip(scores[mixed], success[mixed]):
        diff = sc[ok][:, None] - sc[~ok][None, :]
        aucs.append(float(np.mean((diff > 0) + 0.5 * (diff == 0))))
    gap = (top1 - expected) / (oracle - expected) if oracle > expected else float("nan")
    return {"top1_success": top1, "expected_random_success": expected, "oracle_success": oracle,
            "top1_gap_closed": float(gap),
            "within_scene_auc": float(np.mean(aucs)) if aucs else float("nan"),
            "scenes": int(len(top)), "mixed_scenes": int(mixed.sum())}
