"""Simulation: scenarios and candidate start sets (``scenarios``), the integer program that decides
who avoids whom (``assignment``), the safety-aware controller (``controller``) and the vectorised
simulator (``simulator``).

Imports: ``core``, ``reach``.
"""

from safeinit.core.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "assign_avoiders": "assignment", "assign_avoiders_milp": "assignment",
    "conflict_matrix": "assignment", "is_feasible": "assignment",
    "pair_values": "controller", "controller_params": "controller",
    "conflict_radius": "controller",
    "ScenarioParams": "scenarios", "draw_scenarios": "scenarios", "training_runs": "scenarios",
    "nominal_starts": "scenarios", "nominal_goals": "scenarios",
    "SimulationParams": "simulator", "simulate": "simulator",
})
