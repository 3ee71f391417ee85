"""Evaluation of the selectors: cells of simulated candidates (``cells``, ``cell_files``), the
statistics (``statistics``), the paper's tables (``paper_tables``), selector tables
(``selector_tables``) and the checks of a finished run (``checks``).

Imports: every subpackage below ``studies`` (``core`` ... ``selection``).
"""
