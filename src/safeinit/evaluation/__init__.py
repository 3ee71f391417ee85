"""Evaluation of the selectors: cells of simulated candidates (``cells``, ``cell_files``), the
statistics (``statistics``), the paper's tables (``paper_tables``), selector tables
(``selector_tables``), the cells and tables under model mismatch (``robust_cells``,
``robust_tables``), one selector for any N (``any_n``) and the checks of a finished run
(``checks``).

Imports: every subpackage below ``studies`` (``core`` ... ``selection``).
"""

from safeinit.core.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "Cell": "cells", "evaluate_cell": "cells",
    "read_cell_runs": "cell_files", "write_cell": "cell_files",
    "success_rate": "statistics", "gap_closed": "statistics", "wilson_interval": "statistics",
    "bootstrap_interval": "statistics", "mcnemar_exact": "statistics", "Intervals": "statistics",
    "paper_layout_table": "paper_tables", "comparison_table": "paper_tables",
    "long_table": "paper_tables", "load_paper_tables": "paper_tables",
    "write_csv_atomic": "paper_tables",
    "score_setting": "selector_tables", "selector_rows": "selector_tables",
    "simulate_robust_cell": "robust_cells", "read_robust_cell": "robust_cells",
    "write_robust_cell": "robust_cells",
    "score_level": "robust_tables", "combine_scores": "robust_tables",
    "RobustWorld": "robust_tables",
    "score_any_n": "any_n", "simulate_zero_shot_cell": "any_n", "load_any_n_selector": "any_n",
    "check_cells": "checks",
})
