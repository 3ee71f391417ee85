"""Tests of safeinit.evaluation.statistics: metrics, intervals, McNemar, choices, tables, paper transcription."""

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from safeinit.evaluation import statistics as ev

from safeinit.selection import choice
from safeinit.evaluation import paper_tables
# ----------------------------------------------------------------------------------------------
# a hand-made cell: R = 4 runs, L = 3 candidates, N = 2 vehicles
# ----------------------------------------------------------------------------------------------
SUCCESS = np.array([[True, False, False],
                    [False, False, False],
                    [False, True, True],
                    [True, True, True]])
VIOLATIONS = np.array([[0, 2, 3],
                       [4, 1, 5],
                       [1, 0, 0],
                       [0, 0, 0]])
LEARNED = np.array([0, 1, 2, 0])   # success T F T T, violations 0 1 0 0
RANDOM = np.array([1, 0, 0, 2])    # success F F F T, violations 2 4 1 0
N_VEH = 2


@pytest.fixture(scope="module")
def metrics():
    return ev.cell_metrics(SUCCESS, VIOLATIONS, LEARNED, RANDOM, N_VEH,
                           ev.Intervals(0.95, 200, np.random.default_rng(7)))


def test_success_rate_and_n_col_basic():
    assert ev.success_rate(np.array([True, False, True, True])) == 75.0
    # total 7 violations over 4 runs of 2 vehicles: 7 / 8
    assert ev.n_col(np.array([2, 4, 1, 0]), 2) == pytest.approx(7 / 8)
    assert ev.violations_per_run(np.array([2, 4, 1, 0])) == pytest.approx(7 / 4)


def test_cell_metrics_learned_random(metrics):
    m = metrics
    assert m["n_runs"] == 4 and m["n_candidates"] == 3
    assert m["learned_n_success"] == 3 and m["random_n_success"] == 1
    assert m["learned_p_s"] == 75.0
    assert m["random_p_s"] == 25.0
    assert m["learned_N_col"] == pytest.approx(1 / 8)
    assert m["random_N_col"] == pytest.approx(7 / 8)
    assert m["learned_violations_per_run"] == pytest.approx(0.25)
    assert m["random_violations_per_run"] == pytest.approx(1.75)
    lo, hi = ev.wilson_interval(3, 4, 0.95)
    assert m["learned_p_s_low"] == pytest.approx(100 * lo)
    assert m["learned_p_s_high"] == pytest.approx(100 * hi)
    # paired
    assert m["mcnemar_b"] == 2 and m["mcnemar_c"] == 0
    assert m["mcnemar_p"] == pytest.approx(0.5)      # 2 * P(X <= 0; 2, 1/2) = 2 / 4
    assert m["diff_p_s"] == pytest.approx(50.0)
    assert m["diff_violations_per_run"] == pytest.approx(-1.5)
    assert m["diff_N_col"] == pytest.approx(-0.75)
    assert m["same_choice_runs"] == 0
    assert all(isinstance(v, (int, float)) and not isinstance(v, np.generic) for v in m.values())


def test_cell_metrics_expected_random_and_oracle(metrics):
    m = metrics
    # per-run success fractions 1/3, 0, 2/3, 1 -> 0.5
    assert m["expected_random_p_s"] == pytest.approx(50.0)
    assert m["expected_random_n_success"] == pytest.approx(2.0)
    # per-run mean violations 5/3, 10/3, 1/3, 0 -> 4/3 per run, N_col 2/3
    assert m["expected_random_violations_per_run"] == pytest.approx(4 / 3)
    assert m["expected_random_N_col"] == pytest.approx(2 / 3)
    # oracle: picks 0, 1 (no success; fewest violations), 1, 0 -> success 3/4, violations 0,1,0,0
    assert m["oracle_n_success"] == 3
    assert m["oracle_p_s"] == 75.0
    assert m["oracle_violations_per_run"] == pytest.approx(0.25)
    assert m["oracle_N_col"] == pytest.approx(0.125)
    # oracle is never worse than expected random or either chosen strategy
    for s in ("learned", "random", "expected_random"):
        assert m["oracle_p_s"] >= m[f"{s}_p_s"]
        assert m["oracle_violations_per_run"] <= m[f"{s}_violations_per_run"]
    for s in ev.STRATEGIES:
        assert m[f"{s}_p_s_low"] <= m[f"{s}_p_s"] <= m[f"{s}_p_s_high"]
        assert m[f"{s}_N_col_low"] <= m[f"{s}_N_col_high"]
        assert m[f"{s}_violations_per_run_low"] == pytest.approx(N_VEH * m[f"{s}_N_col_low"])


def test_oracle_choice_rules():
    success = np.array([[False, False, False],   # no success: fewest violations, lowest index
                        [False, True, True],      # first success, even if a failure has 0 viol.
                        [False, False, True]])
    violations = np.array([[3, 1, 1],
                           [0, 0, 0],
                           [0, 2, 0]])
    assert choice.oracle_choice(success, violations).tolist() == [1, 1, 2]


def test_bootstrap_interval_matches_cell_metrics_and_is_deterministic(metrics):
    per_run_learned = VIOLATIONS[np.arange(4), LEARNED] / N_VEH
    lo, hi = ev.bootstrap_interval(per_run_learned, 200, 0.95, np.random.default_rng(7))
    assert metrics["learned_N_col_low"] == pytest.approx(lo)
    assert metrics["learned_N_col_high"] == pytest.approx(hi)
    again = ev.cell_metrics(SUCCESS, VIOLATIONS, LEARNED, RANDOM, N_VEH,
                            ev.Intervals(0.95, 200, np.random.default_rng(7)))
    assert again == metrics
    # constant data: degenerate interval; median statistic supported
    assert ev.bootstrap_interval(np.full(5, 2.0), 50, 0.95, np.random.default_rng(0)) == (2.0, 2.0)
    lo, hi = ev.bootstrap_interval(np.arange(20.0), 300, 0.9, np.random.default_rng(1),
                                   statistic=np.median)
    assert 0.0 <= lo <= 9.5 <= hi <= 19.0


def test_wilson_interval_closed_form():
    k, n, conf = 8, 10, 0.95
    z = stats.norm.ppf(0.975)
    p = k / n
    centre = (p + z**2 / (2 * n)) / (1 + z**2 / n)
    half = z / (1 + z**2 / n) * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2))
    lo, hi = ev.wilson_interval(k, n, conf)
    assert lo == pytest.approx(centre - half, abs=1e-12)
    assert hi == pytest.approx(centre + half, abs=1e-12)
    assert lo == pytest.approx(0.490162, abs=1e-6)
    assert hi == pytest.approx(0.943318, abs=1e-6)
    ci = stats.binomtest(k, n).proportion_ci(conf, method="wilson")
    assert (lo, hi) == pytest.approx((ci.low, ci.high), abs=1e-12)
    assert ev.wilson_interval(0, 10, 0.95)[0] == 0.0
    assert ev.wilson_interval(10, 10, 0.95)[1] == 1.0
    with pytest.raises(ValueError):
        ev.wilson_interval(1, 0, 0.95)


def test_mcnemar_exact():
    # b + c = 7, min = 1: 2 * (C(7,0) + C(7,1)) / 2^7 = 2 * 8 / 128 = 0.125
    assert ev.mcnemar_exact(1, 6) == pytest.approx(0.125)
    assert ev.mcnemar_exact(6, 1) == pytest.approx(0.125)
    assert ev.mcnemar_exact(0, 0) == 1.0
    assert ev.mcnemar_exact(3, 3) == 1.0
    assert ev.mcnemar_exact(0, 5) == pytest.approx(2 / 32)


def test_choose_learned_argmax_lowest_index_ties():
    p = np.array([[0.1, 0.9, 0.9],
                  [0.5, 0.5, 0.5],
                  [0.2, 0.1, 0.3]])
    assert choice.choose_learned(p).tolist() == [1, 0, 2]
    with pytest.raises(ValueError):
        choice.choose_learned(np.array([[0.1, np.nan]]))
    r = choice.choose_random(1000, 10, np.random.default_rng(3))
    assert r.shape == (1000,) and r.min() >= 0 and r.max() <= 9


def test_cell_metrics_rejects_bad_input():
    with pytest.raises(ValueError):
        ev.cell_metrics(SUCCESS, VIOLATIONS[:, :2], LEARNED, RANDOM, 2,
                        ev.Intervals(0.95, 10, np.random.default_rng(0)))
    with pytest.raises(ValueError):
        ev.cell_metrics(SUCCESS, VIOLATIONS, np.array([0, 1, 3, 0]), RANDOM, 2,
                        ev.Intervals(0.95, 10, np.random.default_rng(0)))


# ----------------------------------------------------------------------------------------------
# tables
# ----------------------------------------------------------------------------------------------
def _fake_cells(setting, skip=()):
    cells = []
    for n in (4, 5, 6):
        for f in range(n):
            if (n, f) in skip:
                continue
            cells.append({"setting": setting, "n_vehicles": n, "n_fixed": f,
                          "learned_p_s": 90.0 - f, "random_p_s": 70.0 + 0.25 * f,
                          "learned_N_col": 0.1 * n + 0.0004, "random_N_col": 1.0 / 3.0,
                          "learned_violations_per_run": n * (0.1 * n + 0.0004),
                          "random_violations_per_run": n / 3.0,
                          "mcnemar_p": 0.01, "seconds": 1.5})
    return cells


def test_long_table_sorted_and_unique():
    cells = _fake_cells("v6_r4") + _fake_cells("v5_r5")
    df = paper_tables.long_table(cells[::-1])
    assert list(df.columns[:3]) == ["setting", "n_vehicles", "n_fixed"]
    assert len(df) == 30
    keys = list(zip(df["setting"], df["n_vehicles"], df["n_fixed"]))
    assert keys == sorted(keys)
    with pytest.raises(ValueError):
        paper_tables.long_table(cells + cells[:1])


def test_paper_layout_table_rows_columns_dashes(tmp_path):
    df = paper_tables.long_table(_fake_cells("v6_r4", skip={(6, 2)}) + _fake_cells("v5_r5"))
    t = paper_tables.paper_layout_table(df, "v6_r4")
    assert t.shape == (6, 14)
    assert list(t.columns) == paper_tables.paper_layout_columns(5)
    assert list(t.columns[:4]) == ["N", "strategy", "N_fixed=0 p_s", "N_fixed=0 N_col_per_run"]
    assert t["N"].tolist() == ["4", "4", "5", "5", "6", "6"]
    assert t["strategy"].tolist() == ["Learned", "Random"] * 3
    for _, row in t.iterrows():
        n = int(row["N"])
        for f in range(6):
            cells = (row[f"N_fixed={f} p_s"], row[f"N_fixed={f} N_col_per_run"])
            missing = f >= n or (n, f) == (6, 2)
            assert (cells == ("-", "-")) == missing, (n, f, cells)
    assert t.loc[0, "N_fixed=1 p_s"] == "89.0"
    assert t.loc[1, "N_fixed=1 p_s"] == "70.2"      # 70.25 -> 1 decimal
    # violations per run (the paper's unit), not the text's N_col (0.400, 0.333)
    assert t.loc[0, "N_fixed=0 N_col_per_run"] == "1.602"
    assert t.loc[1, "N_fixed=0 N_col_per_run"] == "1.333"
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    paper_tables.write_csv_atomic(t, a)
    paper_tables.write_csv_atomic(paper_tables.paper_layout_table(df, "v6_r4"), b)
    assert a.read_bytes() == b.read_bytes()
    assert a.read_text().splitlines()[0].startswith(
        "N,strategy,N_fixed=0 p_s,N_fixed=0 N_col_per_run")
    assert not list(tmp_path.glob("*.tmp"))


def test_paper_layout_round_trips_the_paper():
    paper = paper_tables.load_paper_tables()
    wide = paper.pivot(index=["setting", "n_vehicles", "n_fixed"], columns="strategy",
                       values=["p_s", "N_col"])
    wide.columns = [f"{s}_{'violations_per_run' if m == 'N_col' else m}" for m, s in wide.columns]
    t = paper_tables.paper_layout_table(wide.reset_index(), "v6_r4")
    assert t.loc[0, "N_fixed=0 p_s"] == "92.0" and t.loc[0, "N_fixed=0 N_col_per_run"] == "0.425"
    assert t.loc[5, "N_fixed=5 N_col_per_run"] == "4.425"


def test_paper_layout_covers_every_n_fixed_of_seven_vehicles():
    cells = [{"setting": "v6_r4", "n_vehicles": n, "n_fixed": f, "learned_p_s": 50.0 + f,
              "random_p_s": 40.0 + f, "learned_violations_per_run": 0.5 * f,
              "random_violations_per_run": 1.0 + f} for n in (4, 7) for f in range(n)]
    t = paper_tables.paper_layout_table(paper_tables.long_table(cells), "v6_r4", [4, 7])
    assert list(t.columns) == paper_tables.paper_layout_columns(6)
    seven = t[t["N"] == "7"].set_index("strategy")
    for f in range(7):  # N_fixed = 0..6, none dropped
        assert seven.loc["Learned", f"N_fixed={f} p_s"] == f"{50.0 + f:.1f}"
        assert seven.loc["Random", f"N_fixed={f} N_col_per_run"] == f"{1.0 + f:.3f}"
    assert t[t["N"] == "4"].iloc[0]["N_fixed=6 p_s"] == "-"
    with pytest.raises(ValueError, match="max_fixed"):
        paper_tables.paper_layout_table(paper_tables.long_table(cells), "v6_r4", [4, 7], max_fixed=5)


def test_timeouts_per_strategy_and_gap_closed():
    timeout = np.array([[False, True, True],
                        [True, False, True],
                        [False, False, False],
                        [False, False, False]])
    m = ev.cell_metrics(SUCCESS, VIOLATIONS, LEARNED, RANDOM, N_VEH,
                        ev.Intervals(0.95, 50, np.random.default_rng(0)), timeout=timeout)
    # learned picks 0, 1, 2, 0 -> timeouts F F F F; random 1, 0, 0, 2 -> T T F F
    assert m["learned_timeout_runs"] == 0 and m["random_timeout_runs"] == 2
    assert m["expected_random_timeout_runs"] == pytest.approx(2 / 3 + 2 / 3)
    # oracle picks 0, 1 (fewest violations), 1, 0 -> F F F F
    assert m["oracle_timeout_runs"] == 0
    # learned 75, expected random (1/3 + 0 + 2/3 + 1) / 4 = 50, oracle 75 -> the whole gap
    assert m["gap_closed"] == pytest.approx((75 - 50) / (75 - 50))
    assert "learned_timeout_runs" not in ev.cell_metrics(
        SUCCESS, VIOLATIONS, LEARNED, RANDOM, N_VEH,
        ev.Intervals(0.95, 50, np.random.default_rng(0)))
    with pytest.raises(ValueError, match="timeout"):
        ev.cell_metrics(SUCCESS, VIOLATIONS, LEARNED, RANDOM, N_VEH,
                        ev.Intervals(0.95, 50, np.random.default_rng(0)), timeout=timeout[:2])


def test_gap_closed_is_nan_safe():
    assert ev.gap_closed(60.0, 40.0, 80.0) == pytest.approx(0.5)
    assert ev.gap_closed(30.0, 40.0, 80.0) == pytest.approx(-0.25)
    assert math.isnan(ev.gap_closed(50.0, 50.0, 50.0))  # no gap: undefined, not an error
    same = np.ones((3, 2), dtype=bool)
    m = ev.cell_metrics(same, np.zeros((3, 2), int), np.zeros(3, int), np.ones(3, int), 2,
                        ev.Intervals(0.95, 20, np.random.default_rng(0)))
    assert math.isnan(m["gap_closed"])


def test_write_csv_atomic_byte_stable(tmp_path):
    df = paper_tables.long_table(_fake_cells("v5_r5"))
    p = tmp_path / "sub" / "long.csv"
    paper_tables.write_csv_atomic(df, p)
    first = p.read_bytes()
    paper_tables.write_csv_atomic(paper_tables.long_table(_fake_cells("v5_r5")), p)
    assert p.read_bytes() == first
    assert b"\r\n" not in first
    back = pd.read_csv(p)
    assert back["random_N_col"].iloc[0] == pytest.approx(1 / 3, rel=1e-5)


# ----------------------------------------------------------------------------------------------
# the paper's tables
# ----------------------------------------------------------------------------------------------
def _paper_value(df, setting, n, f, strategy, col):
    sel = df[(df.setting == setting) & (df.n_vehicles == n) & (df.n_fixed == f)
             & (df.strategy == strategy)]
    assert len(sel) == 1
    return float(sel[col].iloc[0])


def test_paper_tables_shape():
    df = paper_tables.load_paper_tables()
    assert list(df.columns) == ["setting", "n_vehicles", "n_fixed", "strategy", "p_s", "N_col"]
    assert len(df) == 60
    assert sorted(df.setting.unique()) == ["v5_r5", "v6_r4"]
    for setting in ("v5_r5", "v6_r4"):
        sub = df[df.setting == setting]
        cells = set(zip(sub.n_vehicles, sub.n_fixed))
        assert cells == {(n, f) for n in (4, 5, 6) for f in range(n)}
        assert len(cells) == 15
        strategies = sub.groupby(["n_vehicles", "n_fixed"])["strategy"].apply(sorted)
        assert all(s == ["learned", "random"] for s in strategies)


def test_paper_tables_spot_values():
    df = paper_tables.load_paper_tables()
    assert _paper_value(df, "v5_r5", 4, 1, "learned", "p_s") == 90.0
    assert _paper_value(df, "v5_r5", 4, 1, "random", "p_s") == 66.5
    assert _paper_value(df, "v6_r4", 6, 5, "random", "N_col") == 4.425
    assert _paper_value(df, "v6_r4", 4, 0, "learned", "N_col") == 0.425
    assert _paper_value(df, "v6_r4", 5, 2, "random", "p_s") == 67.0
    assert _paper_value(df, "v5_r5", 5, 2, "random", "N_col") == 8.2
    assert _paper_value(df, "v5_r5", 6, 5, "random", "N_col") == 7.70
    # text: "average number of collisions with our approach is only 25% of ... baseline"
    ratio = (_paper_value(df, "v5_r5", 4, 1, "learned", "N_col")
             / _paper_value(df, "v5_r5", 4, 1, "random", "N_col"))
    assert ratio == pytest.approx(0.25, abs=0.01)


def test_paper_claim_learned_at_least_random():
    df = paper_tables.load_paper_tables()
    w = df.pivot(index=["setting", "n_vehicles", "n_fixed"], columns="strategy",
                 values=["p_s", "N_col"])
    assert (w[("p_s", "learned")] >= w[("p_s", "random")]).all()
    assert (w[("N_col", "learned")] < w[("N_col", "random")]).all()


def test_comparison_table_direction_flags():
    paper = paper_tables.load_paper_tables()
    base = {"setting": "v5_r5", "mcnemar_p": 0.5}
    cells = [
        # agrees on both: learned better on p_s and N_col
        {**base, "n_vehicles": 4, "n_fixed": 0, "learned_p_s": 80.0, "random_p_s": 70.0,
         "learned_N_col": 0.5, "random_N_col": 1.0,
         "learned_violations_per_run": 2.0, "random_violations_per_run": 4.0},
        # reversed on p_s, agrees on N_col
        {**base, "n_vehicles": 5, "n_fixed": 1, "learned_p_s": 60.0, "random_p_s": 65.0,
         "learned_N_col": 0.2, "random_N_col": 0.4,
         "learned_violations_per_run": 1.0, "random_violations_per_run": 2.0},
        # ties (sign 0) never agree with the paper's strict differences
        {**base, "n_vehicles": 6, "n_fixed": 5, "learned_p_s": 50.0, "random_p_s": 50.0,
         "learned_N_col": 0.3, "random_N_col": 0.3,
         "learned_violations_per_run": 1.8, "random_violations_per_run": 1.8},
        # not in the paper (N_fixed >= N): dropped by the inner join
        {**base, "n_vehicles": 4, "n_fixed": 4, "learned_p_s": 50.0, "random_p_s": 40.0,
         "learned_N_col": 0.3, "random_N_col": 0.3,
         "learned_violations_per_run": 1.2, "random_violations_per_run": 1.2},
    ]
    c = paper_tables.comparison_table(paper_tables.long_table(cells), paper)
    assert len(c) == 3
    assert c["direction_agrees_p_s"].tolist() == [True, False, False]
    assert c["direction_agrees_N_col_per_run"].tolist() == [True, True, False]
    assert c["direction_agrees_p_s"].dtype == bool
    row = c.iloc[0]
    assert row["paper_learned_p_s"] == 91.0 and row["paper_random_p_s"] == 68.0
    assert row["paper_learned_N_col_per_run"] == 0.785
    assert row["paper_random_N_col_per_run"] == 3.305
    # ours in the paper's unit: violations per run, never the text's / N
    assert row["ours_learned_N_col_per_run"] == 2.0 and row["ours_random_N_col_per_run"] == 4.0
    assert row["ours_diff_N_col_per_run"] == -2.0
    assert row["ours_diff_p_s"] == 10.0 and row["paper_diff_p_s"] == 23.0
    assert list(c.columns[:3]) == ["setting", "n_vehicles", "n_fixed"]
    for col in ("ours_learned_N_col_per_run", "paper_learned_N_col_per_run",
                "ours_diff_N_col_per_run", "paper_diff_N_col_per_run", "ours_mcnemar_p"):
        assert col in c.columns
    # no column of the comparison mixes in the text's definition
    assert not [col for col in c.columns if col.endswith("_N_col")]
