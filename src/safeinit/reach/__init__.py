"""Reachability: the Dubins dynamics (``dynamics``), the two-car relative system with its
Hamiltonian and optimal inputs (``pair_system``), the Hamilton-Jacobi solver (``hj_solver``) and the
solved value grid with its interpolation and file format (``value_grid``).

Imports: ``core``.
"""
