"""The files of one evaluation cell (rule ``evaluate_cells``): writer and reader in one place.

A cell (setting, N, N_fixed) leaves three files beside each other:

* ``fixed<f>.npz`` -- the per-run arrays (:data:`RUN_ARRAYS`, below), written by
  :func:`safeinit.core.io.write_npz_atomic` with the checksum of its arrays (``_sha256``), read back
  verified by :func:`read_cell_runs`;
* ``fixed<f>.timing.json`` -- ``online_time_s``, the wall time of scoring and choosing (s), kept
  apart because it varies run to run;
* ``fixed<f>.json`` -- the cell's metrics (deterministic), written last, so a cell whose metrics
  file exists is complete.

Arrays, for ``R`` runs of ``L`` candidates of ``N`` vehicles: ``original_states[R, N, 3]``,
``goals[R, N, 2]``, ``candidates[R, L, N, 3]`` (m, m, rad), ``fixed_mask[R, N]``,
``probabilities[R, L]``, ``success[R, L]``, ``violations[R, L]``, ``timeout[R, L]``,
``learned_choice[R]``, ``random_choice[R]``.
"""

from __future__ import annotations

from typing import Iterable, Mapping

from safeinit.core.io import DataFileError, read_npz, write_json_atomic, write_npz_atomic

RUN_ARRAYS = ("original_states", "goals", "candidates", "fixed_mask", "probabilities", "success",
              "violations", "timeout", "learned_choice", "random_choice")
# the first axis of every array is the run; the second of these is the candidate
_PER_CANDIDATE = ("candidates", "probabilities", "success", "violations", "timeout")


def check_runs(runs: Mapping, source="runs", arrays: Iterable[str] = RUN_ARRAYS) -> None:
    """Raise :class:`DataFileError` unless ``runs`` holds ``arrays`` (and, for all of
    :data:`RUN_ARRAYS`, nothing else), all with the same number of runs and the per-candidate
    ones with the same number of candidates."""
    arrays = tuple(arrays)
    missing = [k for k in arrays if k not in runs]
    if missing:
        raise DataFileError(f"{source}: evaluation cell lacks arrays {missing}")
    unknown = sorted(k for k in runs if k not in RUN_ARRAYS)
    if arrays == RUN_ARRAYS and unknown:
        raise DataFileError(f"{source}: evaluation cell has unknown arrays {unknown}")
    n_runs = {k: len(runs[k]) for k in arrays}
    n_cand = {k: runs[k].shape[1] for k in _PER_CANDIDATE if k in arrays}
    if len(set(n_runs.values())) > 1 or len(set(n_cand.values())) > 1:
        raise DataFileError(f"{source}: evaluation cell arrays disagree in shape: runs {n_runs}, "
                            f"candidates {n_cand}")


def write_cell(paths: Mapping[str, str], metrics: dict, timing: dict, runs: Mapping) -> None:
    """Write one cell's ``runs`` (.npz), ``timing`` and ``metrics`` files (``paths`` keyed so),
    each atomically, the metrics last."""
    import numpy as np

    runs = {k: np.asarray(v) for k, v in runs.items()}
    check_runs(runs, paths["runs"])
    write_npz_atomic(paths["runs"], {k: runs[k] for k in RUN_ARRAYS})
    write_json_atomic(paths["timing"], timing)
    write_json_atomic(paths["metrics"], metrics)


def read_cell_runs(path, arrays: Iterable[str] | None = None) -> dict:
    """The arrays of a cell's ``.npz`` (``arrays`` of them, default all), checksum verified;
    :class:`DataFileError` naming the file when it is damaged or not a cell file."""
    wanted = RUN_ARRAYS if arrays is None else tuple(arrays)
    stored = read_npz(path)
    check_runs(stored, path, wanted)
    return {k: stored[k] for k in wanted}
