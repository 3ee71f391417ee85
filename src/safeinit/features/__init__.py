"""Features of a start set: the paper's map (``paper_map``) and the pairwise interaction features
from the value grid (``interaction``).

Imports: ``core``, ``reach``, ``sim``.
"""
