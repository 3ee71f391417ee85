"""Reachability: the Dubins dynamics (``dynamics``), the two-car relative system with its
Hamiltonian and optimal inputs (``pair_system``), the Hamilton-Jacobi solver (``hj_solver``) and the
solved value grid with its interpolation and file format (``value_grid``).

Imports: ``core``.
"""

from safeinit.core.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "wrap_angle": "dynamics", "relative_states": "dynamics",
    "solve_value_grid": "hj_solver", "ConvergenceError": "hj_solver",
    "ValueGrid": "value_grid", "load_value_grid": "value_grid", "save_value_grid": "value_grid",
})
