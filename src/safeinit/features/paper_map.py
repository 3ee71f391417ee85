"""The feature map (``docs/method.md``, "Feature map"): a counter-clockwise order of the vehicles
from a reference direction, then ``6N`` (or ``5N``) numbers.

Order the vehicles by the angle of their initial position about the origin, measured
counter-clockwise from the reference direction and taken in ``[0, 2 pi)``. Two references
(``features.reference``):

- ``midway`` (default): the polar angle ``pi / N`` from the +x axis, midway between slot 0 (polar
  angle 0) and slot 1 (``2 pi / N``). Every start lies within less than half a slot spacing of
  its slot (``ScenarioParams.max_angular_offset``, tested for N = 3..10), so no start can fall on
  either side of the cut and the first vehicle in the order is always the one of slot 1.
- ``twelve_oclock`` (the paper's example): ``a = atan2(-x, y)``, ``0`` at twelve o'clock (the +y
  axis), nine o'clock ``pi/2``, six o'clock ``pi``, three o'clock ``3 pi / 2``. For N = 4 a slot
  lies on twelve o'clock, and its jitter puts it on either side of the cut.

The feature vector is the initial states in that order, then the goals ``(gx, gy)`` in the same
order. Each state is ``(qx, qy, cos th, sin th)`` with ``heading_encoding="cos_sin"`` (default,
``6N`` numbers; continuous in the heading) or ``(qx, qy, th)`` with ``"raw"`` (``5N``; the slot
facing ``-x`` has headings straddling ``+-pi``). The paper-literal map is ``twelve_oclock`` +
``raw``.

Ties and the cut, precisely:
- An angle within ``TWELVE_OCLOCK_TOLERANCE`` (1e-9 rad) below ``2 pi`` counts as ``0``. A vehicle
  a hair clockwise of the reference (where the angle is ``2 pi - tiny`` or, after rounding,
  exactly ``2 pi``) therefore sorts first, together with a vehicle exactly on the reference,
  instead of last. A vehicle a hair counter-clockwise has a tiny positive angle and sorts first
  anyway. Beyond the tolerance the plain angle decides.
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
REFERENCES = ("midway", "twelve_oclock")
DEFAULT_HEADING_ENCODING = "cos_sin"
DEFAULT_REFERENCE = "midway"


def reference_angle(n: int, reference: str = DEFAULT_REFERENCE) -> float:
    """Polar angle (rad, from +x, counter-clockwise) of the reference direction for ``n``
    vehicles: ``pi / n`` (``midway``) or ``pi / 2`` (``twelve_oclock``)."""
    _check_reference(reference)
    return float(np.pi / n) if reference == "midway" else float(np.pi / 2.0)


def clock_angle(positions) -> np.ndarray:
    """Angle (rad) in ``[0, 2 pi)`` of ``positions[..., 2]`` counter-clockwise from twelve
    o'clock: ``atan2(-x, y) mod 2 pi``, with angles within ``TWELVE_OCLOCK_TOLERANCE`` below
    ``2 pi`` snapped to ``0``."""
    positions = np.asarray(positions, dtype=float)
    angle = np.mod(np.arctan2(-positions[..., 0], positions[..., 1]), 2.0 * np.pi)
    angle = np.where(angle >= 2.0 * np.pi - TWELVE_OCLOCK_TOLERANCE, 0.0, angle)
    return angle + 0.0  # turns -0.0 into 0.0


def order_angle(positions, reference: str = DEFAULT_REFERENCE) -> np.ndarray:
    """Angle (rad) in ``[0, 2 pi)`` of ``positions[..., N, 2]`` counter-clockwise from the
    reference direction of ``N = positions.shape[-2]`` vehicles (:func:`reference_angle`), with
    angles within ``TWELVE_OCLOCK_TOLERANCE`` below ``2 pi`` snapped to ``0``. For
    ``twelve_oclock`` this is exactly :func:`clock_angle`."""
    _check_reference(reference)
    positions = np.asarray(positions, dtype=float)
    if reference == "twelve_oclock":
        return clock_angle(positions)
    ref = reference_angle(positions.shape[-2], reference)
    c, s = np.cos(ref), np.sin(ref)
    x, y = positions[..., 0], positions[..., 1]
    # rotate by -ref, so the reference direction becomes +x, then take the polar angle
    angle = np.mod(np.arctan2(-s * x + c * y, c * x + s * y), 2.0 * np.pi)
    angle = np.where(angle >= 2.0 * np.pi - TWELVE_OCLOCK_TOLERANCE, 0.0, angle)
    return angle + 0.0


def ccw_order(states, goals=None, reference: str = DEFAULT_REFERENCE) -> np.ndarray:
    """Permutation ``order[..., N]``: ``order[..., i]`` is the index of the vehicle in position
    ``i`` counter-clockwise from the reference direction (see the module docstring for ties).

    states: ``[..., N, 3]`` (only ``qx, qy, th`` are used); goals: optional ``[..., N, 2]``, used
    only to break ties between vehicles with identical states.
    """
    states = _check_states(states)
    keys = [states[..., 2], np.hypot(states[..., 0], states[..., 1]),
            order_angle(states[..., :2], reference)]
    if goals is not None:
        goals = _check_goals(goals, states)
        keys = [goals[..., 1], goals[..., 0]] + keys
    # np.lexsort: the last key is the primary one; ties in every key keep the input order.
    return np.lexsort(keys, axis=-1)


def feature_vector(states, goals, heading_encoding: str = DEFAULT_HEADING_ENCODING,
                   reference: str = DEFAULT_REFERENCE) -> np.ndarray:
    """Feature vectors ``[..., 5N]`` (raw) or ``[..., 6N]`` (cos_sin) of ``states[..., N, 3]`` and
    ``goals[..., N, 2]``: ordered states ``(qx, qy, th)`` (or ``(qx, qy, cos th, sin th)``) of all
    vehicles, then their goals ``(gx, gy)``, both in the order of ``ccw_order`` from
    ``reference``."""
    _check_encoding(heading_encoding)
    states = _check_states(states)
    goals = _check_goals(goals, states)
    order = ccw_order(states, goals, reference)[..., None]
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


def feature_names(n: int, heading_encoding: str = DEFAULT_HEADING_ENCODING) -> list[str]:
    """Column names matching ``feature_vector``; the suffix is the position in the
    counter-clockwise order (0 = first from the reference direction)."""
    _check_encoding(heading_encoding)
    per_state = ["qx", "qy", "th"] if heading_encoding == "raw" else ["qx", "qy", "cos_th", "sin_th"]
    names = [f"{name}_{i}" for i in range(n) for name in per_state]
    return names + [f"{name}_{i}" for i in range(n) for name in ("gx", "gy")]


def n_features(n: int, heading_encoding: str = DEFAULT_HEADING_ENCODING) -> int:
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


def _check_reference(reference: str) -> None:
    if reference not in REFERENCES:
        raise ValueError(f"features.reference must be one of {REFERENCES}, got {reference!r}")
