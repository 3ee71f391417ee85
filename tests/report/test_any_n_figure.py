"""The any-N figure (safeinit.report.any_n_figure): what it draws is the table's closure per N."""

import numpy as np
import pytest

from safeinit.evaluation.any_n import any_n_cell_rows, any_n_table
from safeinit.report.any_n_figure import any_n_closure


def _table(seed):
    rng = np.random.default_rng(seed)
    rows = []
    for n, zero_shot in ((3, False), (4, False), (5, True)):
        for f in range(n):
            success = rng.random((30, 4)) < 0.5
            cell = {"success": success, "violations": (~success).astype(float),
                    "random_choice": rng.integers(4, size=30)}
            scores = {"set_net_any": success + 0.5 * rng.random(success.shape)}
            if not zero_shot:
                scores["set_net"] = rng.random(success.shape)
            rows += any_n_cell_rows("v6_r4", n, f, cell, scores, [3, 4], zero_shot, 0.95)
    return any_n_table(rows, 0.95)


def test_the_figure_draws_each_selectors_closure_per_n_with_training_n_shaded(tmp_path,
                                                                            saved_figures):
    paths = {}
    for k, setting in enumerate(("v6_r4", "v5_r5")):
        paths[setting] = tmp_path / f"{setting}_any_n.csv"
        _table(k).to_csv(paths[setting], index=False)
    drawn = any_n_closure(paths, tmp_path / "any_n_closure.png")
    assert (tmp_path / "any_n_closure.png").stat().st_size > 10_000
    fig = saved_figures[-1]
    axes = [ax for ax in fig.axes if ax.get_title() in paths]
    assert [ax.get_title() for ax in axes] == ["v6_r4", "v5_r5"]
    for ax, setting in zip(axes, paths):
        lines = {line.get_label(): line for line in ax.get_lines()
                 if not line.get_label().startswith("_")}
        assert set(lines) >= {"set_net_any", "set_net", "random", "rollout"}
        x, y = lines["set_net_any"].get_data()
        assert list(x) == [3, 4, 5]
        assert np.allclose(y, drawn[setting].loc["set_net_any"].to_numpy(dtype=float))
        assert drawn[setting].loc["rollout"].tolist() == pytest.approx([1.0, 1.0, 1.0])
        # set_net has no zero-shot point: a hole at N = 5
        assert np.isnan(lines["set_net"].get_data()[1][-1])
        assert len(ax.patches) == 2  # N = 3 and 4 trained on
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "N in set_net_any's training" in legend and "zero-shot N (never trained on)" in legend
