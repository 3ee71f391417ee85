"""Studies beyond the paper's tables: the protocol study (``protocol``), the number of candidates
(``candidate_sweep``), the three-vehicle safety check (``three_vehicle``), learning curves
(``learning_curve``) and the symmetry check (``symmetry``).

Imports: ``core`` ... ``evaluation``.
"""

from safeinit.core.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "study_cell": "protocol", "study_table": "protocol", "study_summary": "protocol",
    "sweep_cell": "candidate_sweep",
    "check_setting": "three_vehicle",
    "curve_settings": "learning_curve", "curve_point": "learning_curve",
    "curve_table": "learning_curve",
    "outcome_agreement": "symmetry",
})
