"""The runs the figures show, chosen and replayed in one place (the chosen-starts and snapshots
figures of rule figures_n): deterministic, so a figure shows the same runs for the same cell
file."""

from __future__ import annotations

from dataclasses import dataclass

CHOSEN_STARTS_RUNS = 3  # runs drawn in the chosen-starts figure


def snapshot_fixed_count(n):
    """N_fixed of the snapshots figure with fixed vehicles for N vehicles: half of them (at
    least one, and one vehicle still chosen)."""
    return max(1, min(n - 1, n // 2))


@dataclass
class SnapshotShowcase:
    """What a snapshots figure draws: run ``run`` of a cell replayed with its learned and its
    random choice (``rows``: two :class:`~safeinit.report.figures.Replay`), the random choice's
    ``outcome`` in words, and ``convoy``: the :class:`~safeinit.report.figures.Replay` of the
    first run whose random choice timed out, or None."""

    run: int
    rows: list
    outcome: str
    convoy: object | None

    def point_sets(self):
        """The goals and recorded states of the rows (the arena the figures of a (setting, N)
        share; the convoy, another run, may take a larger one of its own)."""
        from safeinit.report.figures import replay_points  # lazy: matplotlib

        return replay_points(self.rows)


def chosen_start_runs(runs, count=CHOSEN_STARTS_RUNS):
    """The runs of the chosen-starts figure (:func:`safeinit.report.figures.showcase_runs`)."""
    from safeinit.report.figures import showcase_runs  # lazy: matplotlib

    return showcase_runs(runs, count)


def snapshot_showcase(runs, grid, sim_params, convoy=True) -> SnapshotShowcase:
    """Choose and replay the runs of the snapshots figure from a cell's ``runs`` arrays
    (:mod:`safeinit.evaluation.cell_files`), on ``grid`` under ``sim_params`` (SimulationParams);
    with ``convoy``, also the first run whose random choice timed out."""
    from safeinit.report.figures import Replay, outcome_text, showcase_runs, timeout_runs  # lazy: matplotlib

    from safeinit.sim.simulator import simulate  # lazy: numba (the table jobs import this module)

    r = showcase_runs(runs, 1, random_failure="violation")[0]

    def replay(label, run, choice):
        start = runs["candidates"][run, choice][None]
        if sim_params.disturbance is not None:  # the cell's seeds are not in its runs arrays
            raise NotImplementedError("snapshot replays under a disturbance need the run's seed")
        result = simulate(start, runs["goals"][run][None], grid, sim_params, record=True)
        fixed = runs["fixed_mask"][run] if "fixed_mask" in runs else None
        return Replay(label, result, runs["goals"][run], fixed)

    rows = [replay(f"{name} choice", r, runs[f"{name}_choice"][r]) for name in ("learned", "random")]
    timeouts = timeout_runs(runs, "random") if convoy else []
    convoy_replay = None
    if timeouts:
        t = timeouts[0]
        convoy_replay = replay(f"run {t}, random choice", t, runs["random_choice"][t])
    chosen = runs["random_choice"][r]
    return SnapshotShowcase(r, rows, outcome_text(runs["success"][r, chosen],
                                                  runs["violations"][r, chosen]), convoy_replay)
