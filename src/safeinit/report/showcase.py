"""The runs the figures show, chosen and replayed in one place (the chosen-starts and snapshots
figures of rule figures_n): deterministic, so a figure shows the same runs for the same cell
file."""

from __future__ import annotations

from dataclasses import dataclass

CHOSEN_STARTS_RUNS = 3  # runs drawn in the chosen-starts figure


@dataclass
class SnapshotShowcase:
    """What the snapshots figure draws: run ``run`` of a cell replayed with its learned and its
    random choice (``rows``: ``[(label, SimulationResult)]``, recorded), the random choice's
    ``outcome`` in words, and ``convoy``: ``(label, result, goals)`` of the first run whose random
    choice timed out, or None."""

    run: int
    rows: list
    outcome: str
    convoy: tuple | None


def chosen_start_runs(runs, count=CHOSEN_STARTS_RUNS):
    """The runs of the chosen-starts figure (:func:`safeinit.report.figures.showcase_runs`)."""
    from safeinit.report.figures import showcase_runs  # lazy: matplotlib

    return showcase_runs(runs, count)


def snapshot_showcase(runs, grid, sim_params) -> SnapshotShowcase:
    """Choose and replay the runs of the snapshots figure from a cell's ``runs`` arrays
    (:mod:`safeinit.evaluation.cell_files`), on ``grid`` under ``sim_params`` (SimulationParams)."""
    from safeinit.report.figures import outcome_text, showcase_runs, timeout_runs  # lazy: matplotlib

    from safeinit.sim.simulator import simulate  # lazy: numba (the table jobs import this module)

    r = showcase_runs(runs, 1, random_failure="violation")[0]

    def replay(run, choice):
        start = runs["candidates"][run, choice][None]
        if sim_params.disturbance is not None:  # the cell's seeds are not in its runs arrays
            raise NotImplementedError("snapshot replays under a disturbance need the run's seed")
        return simulate(start, runs["goals"][run][None], grid, sim_params, record=True)

    rows = [(f"{name} choice", replay(r, runs[f"{name}_choice"][r]))
            for name in ("learned", "random")]
    timeouts = timeout_runs(runs, "random")
    convoy = None
    if timeouts:
        t = timeouts[0]
        convoy = (f"run {t}, random choice", replay(t, runs["random_choice"][t]), runs["goals"][t])
    chosen = runs["random_choice"][r]
    return SnapshotShowcase(r, rows, outcome_text(runs["success"][r, chosen],
                                                  runs["violations"][r, chosen]), convoy)
