"""What a speed benchmark module gives ``benchmarks/run.py``, and the workloads several share.

A module ``benchmarks/bench_<name>.py`` defines

* ``PARAMETERS``: its options and their defaults (plain JSON values; ``run.py --set
  <name>.<key>=<value>`` overrides one);
* ``QUICK``: the overrides of ``--quick`` (a small workload, seconds in all);
* ``cases(params) -> list[Case]``: what to time. A :class:`Case` names its unit of work and
  its configuration; its ``prepare`` builds the inputs (untimed) and returns a
  :class:`Workload`: the callable to time and how many units of work one call does.

and, when its default workload is too long for a routine run, ``IN_DEFAULT_SET = False``
(then it runs only when named). The module has no timing loop: ``run.py`` warms up, repeats and keeps the figures.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from safeinit.sim.assignment import assign_avoiders_nb
from safeinit.sim.controller import control_work, heading_trig, pair_values_seen
from safeinit.core.specs import SolverOptions
from safeinit.reach.hj_solver import solve_value_grid
from safeinit.sim.simulator import kernel_params, simulate
from safeinit.reach.value_grid import load_value_grid
from safeinit.reach.value_grid import save_value_grid

# after safeinit, which pins the CPU kernels of numpy and torch before they load
import numpy as np
from numba import njit

REPO = Path(__file__).resolve().parents[1]
#: pairwise settings of the pipeline: (speed m/s, danger radius m)
SETTINGS = {"v6_r4": (6.0, 4.0), "v5_r5": (5.0, 5.0)}


class MissingInput(Exception):
    """A stored input a case needs (a finished run's grid, model or cell) is absent: the
    runner records the case as skipped with this message instead of failing the run."""


@dataclass(frozen=True)
class Workload:
    """What one case times.

    ``call``: the timed callable (no arguments); its last result goes to ``figures``.
    ``units``: units of work one call does, e.g. ``{"simulations": 2000, "vehicle_steps":
    1.2e6}``; the case's own unit must be among them.
    ``warm_up``: the untimed call before the repeats (numba compilation, torch's first call);
    ``None`` calls ``call`` once, :data:`ALREADY_WARM` skips it (``prepare`` ran ``call``).
    ``figures``: figures of a call's result that are not timings (success share, residual,
    AUC), ``{name: number}``.
    """

    call: Callable[[], Any]
    units: dict[str, float]
    warm_up: Callable[[], Any] | None = None
    figures: Callable[[Any], dict[str, float]] | None = None


def ALREADY_WARM() -> None:
    """Marker warm-up: ``prepare`` already ran the call (it needed the result)."""


@dataclass(frozen=True)
class Case:
    """One timed workload of a benchmark.

    ``name``: unique within the benchmark (``"N6/threads1"``); ``unit``: the unit of work the
    throughput counts (plural noun: ``"simulations"``, ``"nodes"``, ``"rows"``, ``"cells"``);
    ``config``: what the workload is (JSON values), recorded with the figures; ``prepare``:
    builds the inputs and returns the :class:`Workload` (untimed; may raise
    :class:`MissingInput`); ``max_repeat``: a cap on the repeats for calls of a minute;
    ``share_of``: the name of another case of the benchmark whose fastest time this case's
    fastest time is reported as a share of (a part of that workload timed alone).
    """

    name: str
    unit: str
    config: dict[str, Any]
    prepare: Callable[[], Workload] = field(repr=False)
    max_repeat: int | None = None
    share_of: str | None = None


def repo_path(path: str | Path) -> Path:
    """``path`` as given when absolute, else relative to the repository root."""
    path = Path(path)
    return path if path.is_absolute() else REPO / path


def stored_grid(path: str | Path):
    """A value grid file (``.npz``) of a finished run; :class:`MissingInput` when absent."""
    path = repo_path(path)
    if not path.exists():
        raise MissingInput(f"no value grid at {path} (a finished run's value_grids/)")
    return load_value_grid(path)


def grids_of_run(base: Path):
    """``grid_of(setting)``: the value grid of a finished run's folder ``base``, read once."""
    @functools.lru_cache(maxsize=None)
    def grid_of(setting):
        return load_value_grid(require(base / "value_grids" / f"{setting}.npz", "value grid"))
    return grid_of


@functools.lru_cache(maxsize=4)
def cached_grid(setting: str, points: int, cache_dir: str):
    """The ``points``^3 grid of ``setting`` on the default domain, solved once (two threads;
    101^3 takes a few minutes) and kept in ``cache_dir`` across runs."""
    speed, radius = SETTINGS[setting]
    path = Path(cache_dir) / f"grid_{setting}_{points}.npz"
    if path.exists():
        return load_value_grid(path, expected={"speed": speed, "danger_radius": radius})
    print(f"solving the {points}^3 {setting} value grid once -> {path}", flush=True)
    grid = solve_value_grid(speed, radius, options=SolverOptions(n_points=(points,) * 3),
                            threads=2)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_value_grid(path, grid)
    return grid


@dataclass(frozen=True)
class RecordedSteps:
    """Every simulated step of a batch of runs, as the controller saw it at the step's start:
    ``states[K, N, 3]``, ``flying[K, N]``, the previous step's partners ``previous[K, N]`` and
    the pairwise values ``values[K, N, N]`` (m) of :func:`~safeinit.sim.controller.pair_values`."""

    states: np.ndarray
    flying: np.ndarray
    previous: np.ndarray
    values: np.ndarray
    success: float


@njit(cache=True)
def replay_pair_values(states, flying, control, values_out):
    """Pair values of every recorded step (``states[K, N, 3]``) into ``values_out[K, N, N]``;
    ``control`` a :class:`~safeinit.sim.controller.ControllerParams`."""
    work = control_work(states.shape[1])
    for k in range(states.shape[0]):  # as the simulator's step: the headings' trig, then the pairs
        heading_trig(states[k], flying[k], work.cos_heading, work.sin_heading)
        pair_values_seen(states[k], states[k], flying[k], control, values_out[k], work)


@njit(cache=True)
def replay_assignment(values, levels, previous, keep_first, prefer_positive):
    """Solve the assignment of every step of ``values[K, N, N]``; returns a checksum so no
    call is elided."""
    total = 0
    for k in range(values.shape[0]):
        total += assign_avoiders_nb(values[k], levels, previous[k], keep_first,
                                    prefer_positive).sum()
    return total


def controller_of(grid, params):
    """The simulator's controller record for ``grid`` and ``params`` (as ``simulate`` builds it)."""
    return kernel_params(grid, params)[0]


def record_steps(states, goals, grid, params) -> RecordedSteps:
    """Simulate the runs on one thread, recording them, and keep every step they flew."""
    rec = simulate(states, goals, grid, params, record=True, threads=1)
    steps_mask = np.arange(params.n_steps)[None, :] < rec.steps[:, None]
    step_states = np.ascontiguousarray(rec.states[:, :-1][steps_mask])
    step_flying = np.ascontiguousarray(rec.flying[:, :-1][steps_mask])
    previous = np.full_like(rec.partners, -1)  # no partner before the first step
    previous[:, 1:] = rec.partners[:, :-1]
    n = step_states.shape[1]
    values = np.empty((len(step_states), n, n))
    replay_pair_values(step_states, step_flying, controller_of(grid, params), values)
    return RecordedSteps(step_states, step_flying, np.ascontiguousarray(previous[steps_mask]),
                         values, float(rec.success.mean()))


def cell_scenes(cell):
    """The candidates of a stored evaluation cell as scenes: ``states[R x C, N, 3]`` and
    ``goals[R x C, N, 2]`` (each run's goals repeated for its candidates)."""
    runs, n_cand, n = cell["candidates"].shape[:3]
    states = np.ascontiguousarray(cell["candidates"].reshape(-1, n, 3))
    goals = np.broadcast_to(cell["goals"][:, None], (runs, n_cand, n, 2)).reshape(-1, n, 2)
    return states, np.ascontiguousarray(goals)


def require(path: Path, what: str) -> Path:
    """``path`` when it exists, else :class:`MissingInput` naming ``what`` it should hold."""
    if not path.exists():
        raise MissingInput(f"no {what} at {path}")
    return path
