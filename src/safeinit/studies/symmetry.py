"""Does the simulator respect the scene symmetries? Outcomes of scenes and of their images.

``docs/method.md`` ("Symmetry augmentation"). For scenes ``states[R, N, 3]``, ``goals[R, N, 2]``
and a map ``(mirrored, k)`` of :func:`safeinit.datasets.augmentation.group_elements`, simulate the scenes
and their images with the same controller and grid, and compare per run: success, the violation
count, and every vehicle's arrival time (s; vehicles keep their labels under the maps, so vehicle
``i`` of the image is vehicle ``i`` of the original). Rotation of the whole scene is exact in the
dynamics and the goal controller; what can differ is floating-point rounding of the rotated
coordinates, grid interpolation of the rotated relative states (none in the relative frame:
relative states are rotation invariant up to rounding) and, under the mirror, the grid's own
mirror asymmetry and index tie-breaks of the assignment (a mirrored scene can tie the other way).
"""

from __future__ import annotations

import numpy as np

from safeinit.datasets.augmentation import apply
from safeinit.sim.simulator import simulate

#: arrival times agree when they differ by at most this (s); they are multiples of dt otherwise
ARRIVAL_TOLERANCE = 1e-6


def outcome_agreement(states, goals, grid, params, mirrored: bool, k: int, threads=None) -> dict:
    """Fractions of runs whose outcome under the map ``(mirrored, k)`` agrees with the original:
    ``success``, ``violations`` (same count), ``arrival`` (same arrived set and arrival times
    within :data:`ARRIVAL_TOLERANCE`), ``all`` (the three at once); plus ``runs``, the success
    rates of both, and the largest arrival-time difference (s) among runs arriving alike."""
    states = np.asarray(states, dtype=float)
    goals = np.asarray(goals, dtype=float)
    image_states, image_goals = apply(states, goals, mirrored, k)
    # under a disturbance a run and its image share the run's seed (arbitrary: the run's index)
    seeds = np.arange(len(states))
    a = simulate(states, goals, grid, params, threads=threads, run_seeds=seeds)
    b = simulate(image_states, image_goals, grid, params, threads=threads, run_seeds=seeds)
    same_success = a.success == b.success
    same_violations = a.violations == b.violations
    same_arrived = (a.arrived == b.arrived).all(axis=1)
    dt = np.where(a.arrived & b.arrived, np.abs(np.nan_to_num(a.arrival_time)
                                                - np.nan_to_num(b.arrival_time)), 0.0)
    same_arrival = same_arrived & (dt.max(axis=1) <= ARRIVAL_TOLERANCE)
    both = same_success & same_violations & same_arrival
    return {"runs": int(len(states)), "success": float(same_success.mean()),
            "violations": float(same_violations.mean()), "arrival": float(same_arrival.mean()),
            "all": float(both.mean()), "success_rate_original": float(a.success.mean()),
            "success_rate_image": float(b.success.mean()),
            "max_arrival_difference_s": float(dt[same_arrived].max()) if same_arrived.any() else 0.0}
