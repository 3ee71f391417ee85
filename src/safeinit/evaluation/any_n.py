"""One selector for any team size: ``set_net_any`` judged on the cells of every N
(docs/method.md, "One selector for any N").

``set_net_any`` is one set network per setting (:meth:`safeinit.models.set_network.SetNetworkRanker.fit_blocks`)
trained on the scene data of several N (``any_n.train_n``) with scale-free features
(:func:`safeinit.features.set_features._scale_free`). It is judged on

* the **evaluation cells** of every N of ``n_vehicles`` (the rule ``evaluate_cells_N<n>``'s,
  nothing re-simulated), beside the per-N selectors of ``any_n.compare``;
* **zero-shot cells** of every N of ``any_n.zero_shot_n``: drawn exactly as an evaluation cell of
  that N would be (:meth:`safeinit.evaluation.cells.Cell.draw`), every candidate simulated
  (:func:`simulate_zero_shot_cell`), never trained on. No per-N selector exists there: the table
  holds ``set_net_any``, ``random`` and ``rollout`` (the oracle).

:func:`any_n_table` is the table ``tables/<setting>_any_n.csv``: a row per (cell, selector) as in
``*_selectors.csv`` (:func:`safeinit.evaluation.selector_tables.selector_rows`, McNemar against
the per-N ``set_net`` where it exists), then pooled rows per N (``n_fixed = all``; ``gap_closed``
the mean over that N's cells), over the evaluated N (``n_vehicles = evaluated``) and over the
zero-shot N (``n_vehicles = zero_shot``).
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from safeinit.core.io import read_json, write_npz_atomic
from safeinit.core.specs import check_team_size
from safeinit.evaluation.cell_files import check_runs
from safeinit.evaluation.cells import Cell
from safeinit.selection.selectors import load_selector, timed_choice
from safeinit.evaluation.selector_tables import (CELL_ARRAYS, cell_choices, pooled_rows,
                                                 read_cell, rounded_table, selector_rows)

ANY_N_SELECTOR = "set_net_any"
#: the per-N selector ``set_net_any`` is tested against (McNemar)
ANY_N_REFERENCE = "set_net"


def simulate_zero_shot_cell(cell: Cell, n_runs: int, n_candidates: int) -> dict:
    """The arrays :data:`~safeinit.evaluation.selector_tables.CELL_ARRAYS` of an evaluation-only
    cell: its runs and candidates drawn as the evaluation draws them, every candidate simulated."""
    _, goals, candidates, fixed, random_choice = cell.draw(int(n_runs), int(n_candidates))
    result = cell.simulate_candidates(goals, candidates)
    shape = (int(n_runs), int(n_candidates))
    return {"candidates": candidates, "goals": goals, "fixed_mask": fixed,
            "success": result.success.reshape(shape),
            "violations": result.violations.reshape(shape), "random_choice": random_choice}


def write_zero_shot_cell(path, arrays: Mapping[str, np.ndarray]) -> None:
    """Write a zero-shot cell atomically, checked and with its checksum."""
    check_runs(arrays, str(path), CELL_ARRAYS)
    write_npz_atomic(path, {k: np.asarray(arrays[k]) for k in CELL_ARRAYS})


def any_n_cell_rows(setting: str, n: int, n_fixed: int, cell: Mapping[str, np.ndarray],
                    scores: Mapping[str, np.ndarray], train_n: Sequence[int], zero_shot: bool,
                    confidence: float) -> list[dict]:
    """The rows of one cell: every scored selector (``scores``: ``{name: [R, L]}``), ``random``
    and ``rollout``, McNemar against the per-N ``set_net`` when it is scored here; columns
    ``in_training`` (N is one of ``train_n``) and ``zero_shot``."""
    choices = cell_choices(cell, scores, None, ())
    rows = selector_rows(setting, n, n_fixed, cell, choices, confidence, reference=ANY_N_REFERENCE)
    for row in rows:
        row["in_training"] = int(n) in {int(k) for k in train_n}
        row["zero_shot"] = bool(zero_shot)
    return rows


def any_n_table(cell_rows: Sequence[dict], confidence: float) -> pd.DataFrame:
    """The per-cell rows, then pooled rows per (N, selector), over the evaluated N and over the
    zero-shot N (module docstring), rounded as ``*_selectors.csv``."""
    df = pd.DataFrame(list(cell_rows))
    pooled = []
    for n, group in df.groupby("n_vehicles", sort=False):
        pooled += _pooled(group, confidence, n_vehicles=n,
                          in_training=bool(group["in_training"].iloc[0]),
                          zero_shot=bool(group["zero_shot"].iloc[0]))
    for label, part in (("evaluated", df[~df["zero_shot"]]), ("zero_shot", df[df["zero_shot"]])):
        if len(part):
            pooled += _pooled(part, confidence, n_vehicles=label, in_training=False,
                              zero_shot=label == "zero_shot")
    out = pd.concat([df, pd.DataFrame(pooled)], ignore_index=True)
    columns = ["setting", "selector", "n_vehicles", "n_fixed", "in_training", "zero_shot"]
    out = out[columns + [c for c in out.columns if c not in columns]]
    return rounded_table(out)


def _pooled(part: pd.DataFrame, confidence: float, **labels) -> list[dict]:
    """:func:`pooled_rows` of ``part`` labelled; no McNemar for a selector none of whose cells
    has one (the zero-shot cells: no per-N set_net there)."""
    rows = []
    for row in pooled_rows(part, confidence):
        cells = part[part["selector"] == row["selector"]]
        if "mcnemar_b" in cells and cells["mcnemar_b"].isna().all():
            row.update(mcnemar_b=None, mcnemar_c=None, mcnemar_p=None)
        rows.append({**row, **labels})
    return rows


def closure_by_n(table: pd.DataFrame) -> pd.DataFrame:
    """``[selector x N]`` mean gap closed over each N's cells (the pooled per-N rows), N ascending."""
    pooled = table[(table["n_fixed"].astype(str) == "all")
                   & ~table["n_vehicles"].astype(str).isin(["evaluated", "zero_shot"])]
    out = pooled.pivot(index="selector", columns="n_vehicles", values="gap_closed")
    return out[sorted(out.columns, key=int)]


def score_any_n(setting: str, cell_paths: Mapping[tuple, str], zero_shot_paths: Mapping[tuple, str],
                any_selector, per_n_selectors: Mapping[int, Mapping], train_n: Sequence[int],
                confidence: float, progress=None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``(table, timing)`` of one setting: :func:`any_n_table` over the evaluation cells
    (``{(N, N_fixed): path}``, scored by ``any_selector`` and the per-N selectors ``{N: {name:
    selector}}``) and the zero-shot cells (scored by ``any_selector`` alone), and the online wall
    time of ``set_net_any`` per cell (ms: scoring and choosing among all its candidates, one
    thread)."""
    rows, times = [], []
    cells = [(key, path, False) for key, path in sorted(cell_paths.items())]
    cells += [(key, path, True) for key, path in sorted(zero_shot_paths.items())]
    for (n, n_fixed), path, zero_shot in cells:
        cell = read_cell(path)  # an evaluation cell's arrays; a zero-shot cell holds the same
        check_team_size(n, train_n, str(path))
        _, scores_any, seconds = timed_choice(any_selector, cell["candidates"], cell["goals"],
                                              cell["fixed_mask"])
        scores = {ANY_N_SELECTOR: scores_any}
        for name, selector in ({} if zero_shot else per_n_selectors[n]).items():
            scores[name] = selector.score(cell["candidates"], cell["goals"], cell["fixed_mask"])
        rows += any_n_cell_rows(setting, n, n_fixed, cell, scores, train_n, zero_shot, confidence)
        runs, n_cand = cell["success"].shape
        times.append({"setting": setting, "n_vehicles": n, "n_fixed": n_fixed, "runs": runs,
                      "candidates": n_cand, "selector": ANY_N_SELECTOR,
                      "online_ms": 1000.0 * seconds})
        if progress is not None:
            progress(f"{setting} N={n} N_fixed={n_fixed}{' (zero-shot)' if zero_shot else ''}: "
                     + ", ".join(f"{r['selector']} {r['p_s']:.1f}" for r in rows[-len(scores) - 2:]))
    return any_n_table(rows, confidence), pd.DataFrame(times)


class AnyNModelError(ValueError):
    """An any-N model file that is not one, or is used for another setting than its own."""


def load_any_n_selector(model_path, report_path, grid, setting: str | None = None):
    """The fitted ``set_net_any`` of its model file and report, checked: an any-N set network
    (the report says ``n_vehicles: null`` and lists ``train_n``) of ``setting`` (when given), whose
    speed and danger radius are the value grid's. :class:`AnyNModelError` naming the file and the
    settings otherwise."""
    report = read_json(report_path)
    if report.get("n_vehicles", 0) is not None or not report.get("train_n"):
        raise AnyNModelError(f"{report_path}: not an any-N selector (its report gives "
                             f"n_vehicles = {report.get('n_vehicles')!r}, no train_n)")
    own = report.get("setting")
    if setting is not None and own != setting:
        raise AnyNModelError(f"{report_path}: set_net_any of setting {own!r}, asked for setting "
                             f"{setting!r}")
    features = report["feature_map"]
    for key in ("speed", "danger_radius"):
        if key in grid.metadata and float(grid.metadata[key]) != float(features[key]):
            raise AnyNModelError(
                f"{report_path}: set_net_any of setting {own!r} ({key} {features[key]}) with a "
                f"value grid of {key} {grid.metadata[key]} (setting "
                f"{grid.metadata.get('setting')!r}): use the grid of its own setting")
    selector = load_selector(ANY_N_SELECTOR, model_path, report_path=report_path, grid=grid)
    if selector.model.n_vehicles_ is not None:
        raise AnyNModelError(f"{model_path}: a set network of N = {selector.model.n_vehicles_}, "
                             "not an any-N one")
    return selector
