"""The outputs of the robust experiment (rule ``robust_tables``, ``config/robust.yaml``): the
selector, timing and grid tables and the figure of p_s against the disturbance level, from the
score file of every (level, setting) (``safeinit.evaluation.robust_tables``)."""

from safeinit.core.io import read_json
from safeinit.evaluation.paper_tables import write_csv_atomic
from safeinit.evaluation.robust_tables import combine_scores
from safeinit.report.figures import robust_levels


def write_robust_tables(score_paths, levels, confidence, paths):
    """Read the (level, setting) score files (rule ``robust_score``), write the robust selector,
    timing and grid tables (``paths['table']``, ``['timing']``, ``['grid']``, CSV) and the figure
    of p_s against the level (``paths['figure']``); return the selector table."""
    table, timing, grid = combine_scores([read_json(p) for p in score_paths], levels, confidence)
    write_csv_atomic(table, paths["table"])
    write_csv_atomic(timing, paths["timing"])
    write_csv_atomic(grid, paths["grid"])
    robust_levels(table, levels, paths["figure"])
    return table
