"""Range and consistency checks of evaluation cells before they enter the tables.

A cell is the metrics mapping of one (setting, N, N_fixed) evaluation (``evaluation.cell_metrics``,
read from its ``.json``). :func:`check_cells` raises :class:`~safeinit.core.io.DataFileError` naming
the file and the value when a cell is impossible, e.g. an edited ``learned_p_s`` of 970:

- ``n_runs >= 1`` and ``n_candidates >= 1`` are integers;
- for every strategy: ``0 <= p_s_low <= p_s <= p_s_high <= 100`` (percent);
  ``0 <= n_success <= n_runs``, an integer for learned / random / oracle, and
  ``p_s = 100 n_success / n_runs``; ``N_col`` and ``violations_per_run`` are ``>= 0`` and inside
  their intervals ``low <= value <= high``; the oracle (best candidate of each run) succeeds at
  least as often as learned and random;
- McNemar: ``mcnemar_b``, ``mcnemar_c`` integers with ``b + c <= n_runs``, ``0 <= mcnemar_p <= 1``;
  ``b - c = learned_n_success - random_n_success``; ``0 <= same_choice_runs <= n_runs``;
- ``diff_p_s = learned_p_s - random_p_s``.

Keys a cell does not have are not checked (other keys may be added by later versions).
"""

import math

from safeinit.core.io import DataFileError

STRATEGIES = ("learned", "random", "expected_random", "oracle")
COUNTED = ("learned", "random", "oracle")  # strategies whose n_success is a whole number
TOLERANCE = 1e-6  # slack for float round-off in the equalities (percent, or counts)


def _number(cell, key, origin):
    value = cell[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise DataFileError(f"{origin}: {key} is {value!r}, expected a finite number")
    return float(value)


def _count(cell, key, origin, high=None):
    value = _number(cell, key, origin)
    if value != int(value) or value < 0 or (high is not None and value > high):
        limit = f" in [0, {high:g}]" if high is not None else " >= 0"
        raise DataFileError(f"{origin}: {key} is {cell[key]!r}, expected a whole number{limit}")
    return int(value)


def check_cell(cell, origin="cell"):
    """Raise :class:`DataFileError` (message starting with ``origin``, e.g. the file) when one
    cell's values are out of range or inconsistent; return ``None`` otherwise."""
    if not isinstance(cell, dict):
        raise DataFileError(f"{origin}: an evaluation cell must be a mapping")
    for key in ("n_runs", "n_candidates"):
        if key not in cell:
            raise DataFileError(f"{origin}: {key} is missing")
    n_runs = _count(cell, "n_runs", origin)
    _count(cell, "n_candidates", origin)
    if n_runs < 1 or cell["n_candidates"] < 1:
        raise DataFileError(f"{origin}: n_runs and n_candidates must be >= 1")

    def within(key, low, high, value=None):
        value = _number(cell, key, origin) if value is None else value
        if not low - TOLERANCE <= value <= high + TOLERANCE:
            raise DataFileError(f"{origin}: {key} is {cell[key]!r}, outside [{low:g}, {high:g}]")
        return value

    for strategy in STRATEGIES:
        p_key = f"{strategy}_p_s"
        if p_key in cell:
            p_s = within(p_key, 0.0, 100.0)
            if f"{p_key}_low" in cell and f"{p_key}_high" in cell:
                low = within(f"{p_key}_low", 0.0, p_s)
                within(f"{p_key}_high", max(low, p_s), 100.0)
        n_key = f"{strategy}_n_success"
        if n_key in cell:
            if strategy in COUNTED:
                k = _count(cell, n_key, origin, high=n_runs)
            else:
                k = within(n_key, 0.0, n_runs)
            if p_key in cell and abs(100.0 * k / n_runs - cell[p_key]) > TOLERANCE:
                raise DataFileError(f"{origin}: {p_key} is {cell[p_key]!r} but {n_key} = {k} of "
                                    f"n_runs = {n_runs} gives {100.0 * k / n_runs:g}")
        for measure in ("N_col", "violations_per_run"):
            key = f"{strategy}_{measure}"
            if key in cell:
                value = within(key, 0.0, math.inf)
                if f"{key}_low" in cell and f"{key}_high" in cell:
                    low = within(f"{key}_low", 0.0, value)
                    within(f"{key}_high", max(low, value), math.inf)
    for other in ("learned", "random"):
        if "oracle_n_success" in cell and f"{other}_n_success" in cell \
                and cell[f"{other}_n_success"] > cell["oracle_n_success"]:
            raise DataFileError(f"{origin}: {other}_n_success {cell[f'{other}_n_success']!r} "
                                f"exceeds oracle_n_success {cell['oracle_n_success']!r} (the "
                                f"oracle succeeds whenever any candidate does)")
    if "mcnemar_b" in cell and "mcnemar_c" in cell:
        b = _count(cell, "mcnemar_b", origin, high=n_runs)
        c = _count(cell, "mcnemar_c", origin, high=n_runs)
        if b + c > n_runs:
            raise DataFileError(f"{origin}: mcnemar_b + mcnemar_c = {b + c} exceeds n_runs = "
                                f"{n_runs}")
        if "learned_n_success" in cell and "random_n_success" in cell \
                and b - c != cell["learned_n_success"] - cell["random_n_success"]:
            raise DataFileError(f"{origin}: mcnemar_b - mcnemar_c = {b - c} but learned_n_success"
                                f" - random_n_success = "
                                f"{cell['learned_n_success'] - cell['random_n_success']}")
    if "mcnemar_p" in cell:
        within("mcnemar_p", 0.0, 1.0)
    if "same_choice_runs" in cell:
        _count(cell, "same_choice_runs", origin, high=n_runs)
    if {"diff_p_s", "learned_p_s", "random_p_s"} <= set(cell):
        expected = cell["learned_p_s"] - cell["random_p_s"]
        if abs(_number(cell, "diff_p_s", origin) - expected) > TOLERANCE:
            raise DataFileError(f"{origin}: diff_p_s is {cell['diff_p_s']!r}, but learned_p_s - "
                                f"random_p_s = {expected:g}")


def check_cells(cells, origins):
    """:func:`check_cell` on each cell, with ``origins[i]`` (the cell's file) in the message."""
    cells, origins = list(cells), [str(o) for o in origins]
    if len(cells) != len(origins):
        raise ValueError(f"{len(cells)} cells but {len(origins)} origins")
    for cell, origin in zip(cells, origins):
        check_cell(cell, origin)
