"""Features of a start set: the paper's map (``paper_map``), the pairwise interaction features
from the value grid (``interaction``) and the set network's per-vehicle and per-pair features
(``set_features``).

Imports: ``core``, ``reach``, ``sim``.
"""
