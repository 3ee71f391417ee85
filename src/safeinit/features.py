"""The feature map of METHOD 6: counter-clockwise order from twelve o'clock, then ``5N`` numbers.

Order the vehicles by the angle of their initial position about the origin,
``a = atan2(-x, y)`` taken in ``[0, 2 pi)``: ``a = 0`` at twelve o'clock (the +y axis) and growing
counter-clockwise (nine o'clock, the -x axis, is ``pi/2``; six o'clock ``pi``; three o'clock
``3 pi / 2``). The feature vector is the initial states ``(qx, qy, th)`` in that order, then the goals
``(gx, gy)`` in the same order (``5N``); with ``heading_encoding="cos_sin"`` each heading becomes
``(cos th, sin th)`` (``6N``).

Ties and twelve o'clock, precisely:
- An angle within ``TWELVE_OCLOCK_TOLERANCE`` (1e-9 rad) below ``2 pi`` counts as ``0``. A vehicle
  a hair clockwise of twelve o'clock (tiny ``x > 0``, where ``atan2`` gives ``2 pi - tiny`` or,
  after rounding, exactly ``2 pi``) therefore sorts first, together with a vehicle exactly at
  twelve o'clock, instead of last. A vehicle a hair counter-clockwise (tiny ``x < 0``) has a tiny
  positive angle and sorts first anyway. Beyond the tolerance the plain angle decides.
- Vehicles with equal (snapped) angles are ordered by distance from the origin (nearer first),
  then heading, then goal x, goal y (when goals are given), and only then by input index (the
  sort is stable). So the order, and hence the feature vector, depends on the input order only
  for vehicles that are identical in every one of these keys, and then the feature vector is the
  same whatever order they take.

Every function is vectorised over leading batch dimensions: ``states[..., N, 3]``,
``goals[..., N, 2]``.
"""

from __future__ import annotations

import numpy as np

TWELVE_OCLOCK_TOLERANCE = 1e-9
HEADING_ENCODINGS = ("raw", "cos_sin")


def clock_angle(positions) -> np.ndarray:
    """Angle (rad) in ``[0, 2 pi)`` of ``positions[..., 2]`` counter-clockwise from twelve
    o'clock: ``atan2(-x, y) mod 2 pi``, with angles within ``TWELVE_OCLOCK_TOLERANCE`` below
    ``2 pi`` snapped to ``0``."""
    positions = np.asarray(positions, dtype=float)
    angle = np.mod(np.arctan2(-positions[..., 0], positions[..., 1]), 2.0 * np.pi)
    angle = np.where(angle >= 2.0 * np.pi - TWELVE_OCLOCK_TOLERANCE, 0.0, angle)
    return angle + 0.0  # turns -0.0 into 0.0


def ccw_order(states, goals=None) -> np.ndarray:
    """Permutation ``order[..., N]``: ``order[..., i]`` is the index of the vehicle in position
    ``i`` counter-clockwise from twelve o'clock (see the module docstring for ties).

    states: ``[..., N, 3]`` (only ``qx, qy, th`` are used); goals: optional ``[..., N, 2]``, used
    only to break ties between vehicles with identical states.
    """
    states = _check_states(states)
    keys = [states[..., 2], np.hypot(states[..., 0], states[..., 1]), clock_angle(states[..., :2])]
    if goals is not None:
        goals = _check_goals(goals, states)
        keys = [goals[..., 1], goals[..., 0]] + keys
    # np.lexsort: the last key is the primary one; ties in every key keep the input order.
    return np.lexsort(keys, axis=-1)


def feature_vector(states, goals, heading_encoding: str = "raw") -> np.ndarray:
    """Feature vectors ``[..., 5N]`` (raw) or ``[..., 6N]`` (cos_sin) of ``states[..., N, 3]`` and
    ``goals[..., N, 2]``: ordered states ``(qx, qy, th)`` (or ``(qx, qy, cos th, sin th)``) of all
    vehicles, then their goals ``(gx, gy)``, both in the order of ``ccw_order``."""
    _check_encoding(heading_encoding)
    states = _check_states(states)
    goals = _check_goals(goals, states)
    order = ccw_order(states, goals)[..., None]
    ordered_states = np.take_along_axis(states, order, axis=-2)
    ordered_goals = np.take_along_axis(goals, order, axis=-2)
    if heading_encoding == "cos_sin":
        heading = ordered_states[..., 2]
        ordered_states = np.concatenate(
            [ordered_states[..., :2], np.cos(heading)[..., None], np.sin(heading)[..., None]],
            axis=-1)
    lead = states.shape[:-2]
    return np.concatenate([ordered_states.reshape(lead + (-1,)),
                           ordered_goals.reshape(lead + (-1,))], axis=-1)


def feature_names(n: int, heading_encoding: str = "raw") -> list[str]:
    """Column names matching ``feature_vector``; the suffix is the position in the
    counter-clockwise order (0 = first from twelve o'clock)."""
    _check_encoding(heading_encoding)
    per_state = ["qx", "qy", "th"] if heading_encoding == "raw" else ["qx", "qy", "cos_th", "sin_th"]
    names = [f"{name}_{i}" for i in range(n) for name in per_state]
    return names + [f"{name}_{i}" for i in range(n) for name in ("gx", "gy")]


def n_features(n: int, heading_encoding: str = "raw") -> int:
    """Length of the feature vector: ``5N`` (raw) or ``6N`` (cos_sin)."""
    _check_encoding(heading_encoding)
    return (5 if heading_encoding == "raw" else 6) * n


def _check_states(states) -> np.ndarray:
    states = np.asarray(states, dtype=float)
    if states.ndim < 2 or states.shape[-1] != 3:
        raise ValueError(f"states must be [..., N, 3], got shape {states.shape}")
    return states


def _check_goals(goals, states: np.ndarray) -> np.ndarray:
    goals = np.asarray(goals, dtype=float)
    if goals.shape != states.shape[:-1] + (2,):
        raise ValueError(f"goals must be {states.shape[:-1] + (2,)} to match states "
                         f"{states.shape}, got {goals.shape}")
    return goals


def _check_encoding(heading_encoding: str) -> None:
    if heading_encoding not in HEADING_ENCODINGS:
        raise ValueError(f"heading_encoding must be one of {HEADING_ENCODINGS}, "
                         f"got {heading_encoding!r}")
