"""Figures and report tables (``figures``, ``showcase``, ``tables``, ``robust_outputs``,
``any_n_figure``).

Imports: ``core`` ... ``studies``.
"""

from safeinit.core.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "value_grid_slices": "figures", "chosen_starts": "figures", "snapshots": "figures",
    "roc_curves": "figures", "success_by_cell": "figures", "selector_closure": "figures",
    "chosen_start_runs": "showcase", "snapshot_showcase": "showcase",
    "paper_layout_html": "tables", "read_layout": "tables",
    "robust_levels": "figures", "write_robust_tables": "robust_outputs",
    "any_n_closure": "any_n_figure",
})
