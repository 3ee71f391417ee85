"""Scenarios: nominal starts and goals, the proposed starts, the neighbourhood box, candidates.

``docs/method.md`` ("Scenarios", "Evaluation protocol", "Training data"). Units: metres and
radians. A vehicle state is ``(qx, qy, th)``;
a batch of runs is ``states[R, N, 3]`` and ``goals[R, N, 2]``. Every random draw comes from a
``numpy.random.Generator`` passed in by the caller; nothing here touches global random state.

Per-run seeding (ARCHITECTURE.md: every run has its own seed) is the caller's business: call a
``draw_*`` function with ``count=1`` on each run's generator and concatenate, or with
``count=R`` on one generator when a single stream is wanted. The order of draws inside each
function is fixed, so equal generators give equal scenarios.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any, Mapping

import numpy as np

#: The readings of the evaluation protocol (``scenario.protocol``), see :class:`ScenarioParams`.
PROTOCOLS = ("region", "jittered", "box_jitter")
from safeinit.core.specs import DEFAULT_PROTOCOL  # re-exported: the protocol's default lives with the specs
from safeinit.core.specs import ScenarioSpec

# Tolerance (m) for "this goal lies on that start": nominal points sit on a circle of radius
# >= 10 m with neighbours >= 5 m apart, so anything far below that and far above rounding works.
_SAME_POINT_TOLERANCE = 1e-6


def wrap_angle(angle):
    """Wrap angles (rad) to ``[-pi, pi)``: ``(a + pi) % (2 pi) - pi``, the formula of
    ``dynamics.wrap_angle``, kept here in plain numpy so that drawing scenarios does not import
    numba."""
    return (np.asarray(angle, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class ScenarioParams:
    """Geometry of the scenarios and of the neighbourhood box (config keys in brackets).

    base_radius, radius_per_vehicle: nominal circle radius ``base + per_vehicle * (N - 3)`` (m)
        [``scenario.base_radius``, ``scenario.radius_per_vehicle``].
    origin_jitter_xy, origin_jitter_heading: half-widths of the uniform jitter of the proposed
        start around the nominal start under protocol ``jittered`` (m, rad)
        [``scenario.origin_jitter_*``]; unused by the other readings.
    box_xy, box_heading: half-widths of the box (m, rad) [``candidates.box_*``]: a vehicle's
        *region* is this box around its slot (nominal start); training states are uniform in it.
    protocol: the reading of the evaluation protocol [``scenario.protocol``]:

        - ``region`` (default): the proposed start of every vehicle is one uniform draw in its
          region (the training distribution); fixed vehicles keep it in every candidate; a movable
          vehicle's candidates are fresh uniform draws in its region (the box around its *slot*).
        - ``jittered`` (the first default): proposed start = slot + ``U(+-origin_jitter)``;
          candidates in the box around the *proposed start*.
        - ``box_jitter``: proposed start = slot + ``U(+-box)`` (the same draw as ``region``);
          candidates in the box around the *proposed start*.

        Training data are drawn in the region in every reading (:func:`training_runs`).
    """

    base_radius: float = 10.0
    radius_per_vehicle: float = 2.0
    origin_jitter_xy: float = 1.0
    origin_jitter_heading: float = np.pi / 10.0
    box_xy: float = 3.0
    box_heading: float = np.pi / 5.0
    protocol: str = DEFAULT_PROTOCOL

    def __post_init__(self) -> None:
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"scenario.protocol must be one of {PROTOCOLS}, got {self.protocol!r}")
        for name in ("base_radius", "origin_jitter_xy", "origin_jitter_heading", "box_xy",
                     "box_heading"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"ScenarioParams.{name} must be finite and >= 0, got {value!r}")
        if not np.isfinite(self.radius_per_vehicle):
            raise ValueError("ScenarioParams.radius_per_vehicle must be finite")

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> "ScenarioParams":
        """Read ``config["scenario"]`` and ``config["candidates"]`` (the validated config dict)
        through :class:`safeinit.core.specs.ScenarioSpec`."""
        return cls.from_spec(ScenarioSpec.from_config(config))

    @classmethod
    def from_spec(cls, spec) -> "ScenarioParams":
        """The validated parameters of a :class:`safeinit.core.specs.ScenarioSpec` (same fields)."""
        return cls(**{f.name: getattr(spec, f.name) for f in fields(spec)})

    def nominal_radius(self, n: int) -> float:
        """Radius (m) of the nominal start circle for ``n`` vehicles."""
        return nominal_radius(n, self.base_radius, self.radius_per_vehicle)

    def proposal_half_widths(self) -> tuple[float, float]:
        """Half-widths ``(xy in m, heading in rad)`` of the uniform draw of the proposed start
        around its slot: the origin jitter for ``jittered``, the box otherwise."""
        if self.protocol == "jittered":
            return self.origin_jitter_xy, self.origin_jitter_heading
        return self.box_xy, self.box_heading

    def start_half_width_xy(self) -> float:
        """Largest ``|dx|`` (= largest ``|dy|``, m) of any evaluation start (proposed start or
        candidate) or training state from its slot: ``box`` for ``region``, ``origin_jitter +
        box`` for ``jittered``, ``2 box`` for ``box_jitter``."""
        if self.protocol == "region":
            return self.box_xy
        return self.proposal_half_widths()[0] + self.box_xy

    def max_angular_offset(self, n: int) -> float:
        """Largest angle (rad) about the origin between any start (see
        :meth:`start_half_width_xy`) and its slot, for ``n`` vehicles: a square of half-width
        ``h`` around a point at radius ``R`` subtends at most ``arcsin(h sqrt(2) / R)`` (its
        corner); ``pi`` when the square reaches the origin."""
        reach = self.start_half_width_xy() * np.sqrt(2.0)
        radius = self.nominal_radius(n)
        return float(np.pi) if reach >= radius else float(np.arcsin(reach / radius))


@dataclass(frozen=True)
class Scenarios:
    """The original proposed starts and the goals of ``R`` runs of ``N`` vehicles.

    original_states: ``[R, N, 3]`` the proposed starts (slot plus the protocol's jitter,
        :meth:`ScenarioParams.proposal_half_widths`), headings in ``[-pi, pi)``.
    slot_states: ``[R, N, 3]`` the nominal start (slot) of each vehicle.
    goals: ``[R, N, 2]`` goal position of each vehicle (m).
    start_slots: ``[R, N]`` index of the nominal start each vehicle was assigned to.
    goal_slots: ``[R, N]`` index of the goal each vehicle was assigned to (goal ``j`` is the
        antipode of nominal start ``j``).
    """

    original_states: np.ndarray
    goals: np.ndarray
    start_slots: np.ndarray
    goal_slots: np.ndarray
    slot_states: np.ndarray | None = None

    def __post_init__(self) -> None:
        states = self.original_states
        if states.ndim != 3 or states.shape[2] != 3:
            raise ValueError(f"original_states must be [R, N, 3], got {states.shape}")
        r, n = states.shape[:2]
        if self.goals.shape != (r, n, 2):
            raise ValueError(f"goals must be [{r}, {n}, 2], got {self.goals.shape}")
        for name in ("start_slots", "goal_slots"):
            if getattr(self, name).shape != (r, n):
                raise ValueError(f"{name} must be [{r}, {n}], got {getattr(self, name).shape}")
        if self.slot_states is not None and self.slot_states.shape != states.shape:
            raise ValueError(f"slot_states must be {states.shape}, got {self.slot_states.shape}")

    @property
    def n_runs(self) -> int:
        return int(self.original_states.shape[0])

    @property
    def n_vehicles(self) -> int:
        return int(self.original_states.shape[1])


def nominal_radius(n: int, base_radius: float = 10.0, radius_per_vehicle: float = 2.0) -> float:
    """Radius (m) of the nominal start circle: ``base_radius + radius_per_vehicle * (n - 3)``."""
    _check_vehicle_count(n)
    return float(base_radius + radius_per_vehicle * (n - 3))


def nominal_starts(n: int, base_radius: float = 10.0, radius_per_vehicle: float = 2.0) -> np.ndarray:
    """Nominal starts ``[N, 3]``: vehicle ``k`` at polar angle ``2 pi k / N`` (from the +x axis) on
    the nominal circle, heading to the centre (``angle + pi``, wrapped to ``[-pi, pi)``)."""
    radius = nominal_radius(n, base_radius, radius_per_vehicle)
    angle = 2.0 * np.pi * np.arange(n) / n
    return np.stack([radius * np.cos(angle), radius * np.sin(angle), wrap_angle(angle + np.pi)],
                    axis=-1)


def nominal_goals(n: int, base_radius: float = 10.0, radius_per_vehicle: float = 2.0) -> np.ndarray:
    """Goals ``[N, 2]``: goal ``j`` is the antipode ``-p_j`` of nominal start ``j`` (m)."""
    return -nominal_starts(n, base_radius, radius_per_vehicle)[:, :2]


def goal_on_start_table(n: int) -> np.ndarray:
    """``[N, N]`` bool: entry ``[s, g]`` is True when goal ``g`` lies on nominal start ``s``.

    Goal ``g`` is the antipode of start ``g``, which is start ``g + N/2`` when ``N`` is even; for
    odd ``N`` no goal lies on any start and the table is all False. The table is computed from the
    geometry (unit circle), not from that formula, so it states what the rule means.
    """
    starts = nominal_starts(n, 1.0, 0.0)[:, :2]
    goals = nominal_goals(n, 1.0, 0.0)
    distance = np.linalg.norm(starts[:, None, :] - goals[None, :, :], axis=-1)
    return distance < _SAME_POINT_TOLERANCE


def draw_goal_permutation(rng: np.random.Generator, n: int, start_slots=None) -> np.ndarray:
    """Uniformly random goal assignment ``[N]``: vehicle ``k`` gets goal ``perm[k]``.

    Rule (METHOD 4: "redrawn while some vehicle's goal is its own nominal start"), read as
    geometry: the permutation is redrawn while some vehicle's goal *location* coincides with the
    location of the nominal start that vehicle was assigned to (``start_slots[k]``; identity when
    None). Such a vehicle would start on top of its own goal and take no part in the run.

    Why this reading: the goals are the antipodes of the starts, so "goal equals own start" can
    only mean a location match; for even N goal ``j`` sits on start ``j + N/2``, so the check
    removes every permutation with ``perm[k] == (start_slots[k] + N/2) mod N`` for some ``k``
    (about ``1/e`` of them are kept). For odd N no goal lies on a start and every permutation is
    accepted. The other reading, "no vehicle may get the antipode of its own start"
    (``perm[k] != start_slots[k]``), would forbid the straight-across crossings that make the
    scenario hard and is not what the words say.

    The result is uniform over the accepted permutations (rejection sampling).
    """
    _check_vehicle_count(n)
    slots = np.arange(n) if start_slots is None else np.asarray(start_slots, dtype=int)
    if slots.shape != (n,) or sorted(slots.tolist()) != list(range(n)):
        raise ValueError(f"start_slots must be a permutation of 0..{n - 1}, got {slots!r}")
    forbidden = goal_on_start_table(n)
    while True:
        perm = rng.permutation(n)
        if not forbidden[slots, perm].any():
            return perm


def draw_scenarios(rng: np.random.Generator, n: int, count: int, params: ScenarioParams) -> Scenarios:
    """Draw ``count`` runs: for each, a uniformly random assignment of vehicles to nominal starts,
    a goal permutation (``draw_goal_permutation``), then the proposed start: the slot plus a
    uniform jitter of half-widths :meth:`ScenarioParams.proposal_half_widths` in x, y and heading
    (wrapped): ``+-origin_jitter`` for protocol ``jittered``, ``+-box`` (a uniform draw in the
    region) for ``region`` and ``box_jitter``.

    Draw order per run: start assignment, goal permutation (with its redraws), then the jitter of
    all runs at once (x and y, then heading). The order is the same for every protocol, so the
    readings share slots and goals, and with ``jittered`` the draws are those of the first
    version of this function.
    """
    _check_count(count)
    starts = nominal_starts(n, params.base_radius, params.radius_per_vehicle)
    goal_points = nominal_goals(n, params.base_radius, params.radius_per_vehicle)
    start_slots = np.empty((count, n), dtype=np.int64)
    goal_slots = np.empty((count, n), dtype=np.int64)
    for run in range(count):
        start_slots[run] = rng.permutation(n)
        goal_slots[run] = draw_goal_permutation(rng, n, start_slots[run])
    half_xy, half_th = params.proposal_half_widths()
    jitter_xy = rng.uniform(-half_xy, half_xy, size=(count, n, 2))
    jitter_th = rng.uniform(-half_th, half_th, size=(count, n))
    nominal = starts[start_slots]
    original = np.empty((count, n, 3))
    original[..., :2] = nominal[..., :2] + jitter_xy
    original[..., 2] = wrap_angle(nominal[..., 2] + jitter_th)
    return Scenarios(original_states=original, goals=goal_points[goal_slots].copy(),
                     start_slots=start_slots, goal_slots=goal_slots, slot_states=nominal)


def draw_in_box(rng: np.random.Generator, original_states, box_xy: float, box_heading: float,
                movable_mask=None, centre_states=None) -> np.ndarray:
    """Uniform draw in the box around ``centre_states[..., N, 3]`` (default: the original
    states ``original_states[..., N, 3]``).

    Each movable vehicle gets ``x + U(-box_xy, box_xy)``, ``y + U(-box_xy, box_xy)``,
    ``th + U(-box_heading, box_heading)`` (wrapped to ``[-pi, pi)``) about its centre; vehicles
    where ``movable_mask[..., N]`` (broadcast against the states' leading shape) is False keep
    their *original* state exactly. The offsets of all vehicles are drawn whatever the mask, so
    the random stream does not depend on which vehicles are fixed. Returns an array of the
    states' shape.
    """
    original = np.asarray(original_states, dtype=float)
    if original.ndim < 2 or original.shape[-1] != 3:
        raise ValueError(f"original_states must be [..., N, 3], got {original.shape}")
    centre = original if centre_states is None else np.broadcast_to(
        np.asarray(centre_states, dtype=float), original.shape)
    offset_xy = rng.uniform(-box_xy, box_xy, size=original.shape[:-1] + (2,))
    offset_th = rng.uniform(-box_heading, box_heading, size=original.shape[:-1])
    drawn = np.empty_like(original)
    drawn[..., :2] = centre[..., :2] + offset_xy
    drawn[..., 2] = wrap_angle(centre[..., 2] + offset_th)
    if movable_mask is None:
        return drawn
    movable = np.broadcast_to(np.asarray(movable_mask, dtype=bool), original.shape[:-1])
    return np.where(movable[..., None], drawn, original)


def draw_fixed_mask(rng: np.random.Generator, n: int, n_fixed: int, count: int | None = None) -> np.ndarray:
    """Which vehicles may not move: ``[count, N]`` bool (``[N]`` when ``count`` is None) with
    exactly ``n_fixed`` True entries per run, the fixed set uniform over all subsets of that size,
    drawn independently per run."""
    _check_vehicle_count(n)
    if not 0 <= n_fixed <= n:
        raise ValueError(f"n_fixed must be in 0..{n}, got {n_fixed}")
    rows = 1 if count is None else _check_count(count)
    order = np.argsort(rng.random((rows, n)), axis=1)
    mask = np.zeros((rows, n), dtype=bool)
    np.put_along_axis(mask, order[:, :n_fixed], True, axis=1)
    return mask[0] if count is None else mask


def draw_candidates(rng: np.random.Generator, original_states, n_candidates: int, n_fixed: int,
                    params: ScenarioParams, slot_states=None) -> tuple[np.ndarray, np.ndarray]:
    """Candidate start sets for evaluation (``docs/method.md``, "Evaluation protocol").

    original_states: ``[R, N, 3]`` proposed starts; slot_states: ``[R, N, 3]`` the vehicles'
    slots (``Scenarios.slot_states``), needed by protocol ``region``. Draws the fixed mask of
    each run (``draw_fixed_mask``), then ``n_candidates`` (``L``) draws in the box per run, around
    the slot (``region``) or around the proposed start (``jittered``, ``box_jitter``); fixed
    vehicles keep their proposed start in every candidate. The draws are the same in every
    reading; only the centre of the box differs. Returns ``(candidates[R, L, N, 3],
    fixed_mask[R, N])``.
    """
    original = np.asarray(original_states, dtype=float)
    if original.ndim != 3 or original.shape[2] != 3:
        raise ValueError(f"original_states must be [R, N, 3], got {original.shape}")
    if n_candidates < 1:
        raise ValueError(f"n_candidates must be >= 1, got {n_candidates}")
    runs, n = original.shape[:2]
    centre = None
    if params.protocol == "region":
        if slot_states is None:
            raise ValueError("protocol 'region' draws candidates around the slots: pass slot_states")
        slots = np.asarray(slot_states, dtype=float)
        if slots.shape != original.shape:
            raise ValueError(f"slot_states must be {original.shape}, got {slots.shape}")
        centre = slots[:, None]
    fixed_mask = draw_fixed_mask(rng, n, n_fixed, runs)
    repeated = np.broadcast_to(original[:, None], (runs, n_candidates, n, 3))
    candidates = draw_in_box(rng, repeated, params.box_xy, params.box_heading,
                             movable_mask=~fixed_mask[:, None, :], centre_states=centre)
    return candidates, fixed_mask


def training_runs(rng: np.random.Generator, n: int, count: int,
                  params: ScenarioParams) -> tuple[np.ndarray, np.ndarray]:
    """The data-generation draw (``docs/method.md``, "Training data"), the same in every
    protocol: a start assignment, a goal permutation, then for every vehicle a uniform draw in
    its region (the box around its slot, no origin jitter): exactly the ``region`` proposed
    start (``draw_scenarios`` with ``protocol="region"``), so training states follow the
    distribution of the ``region`` candidates and proposed starts.
    Returns ``(initial_states[count, N, 3], goals[count, N, 2])``."""
    scenarios = draw_scenarios(rng, n, count, replace(params, protocol="region"))
    return scenarios.original_states, scenarios.goals


def _check_vehicle_count(n: int) -> None:
    if int(n) != n or n < 1:
        raise ValueError(f"number of vehicles must be a positive integer, got {n!r}")


def _check_count(count: int) -> int:
    if int(count) != count or count < 0:
        raise ValueError(f"count must be a non-negative integer, got {count!r}")
    return int(count)
