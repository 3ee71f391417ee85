"""Studies beyond the paper's tables: the protocol study (``protocol``), the number of candidates
(``candidate_sweep``), the three-vehicle safety check (``three_vehicle``), learning curves
(``learning_curve``) and the symmetry check (``symmetry``).

Imports: ``core`` ... ``evaluation``.
"""
