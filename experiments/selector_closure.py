"""Closure of the interaction selector's model variants on a finished run's stored outputs.

For every (setting, N) of a finished run of ``config.yaml``: the interaction features of the
training shards (``data/<setting>/N<n>/*.parquet``), one fit per model variant with the split and
seed that rule ``train_selector_interaction_gbm`` uses, then the share of the expected-random ->
oracle gap closed on every stored evaluation cell (``evaluation/<setting>/N<n>/fixed<f>.npz``;
the definition of ``tables/<setting>_selectors.csv``). Prints per variant the mean closure over
the cells (per setting and over all), the pooled McNemar p against the stored ``paper_mlp``
(``selectors/<setting>/N<n>/paper_mlp.pt``), the training CPU time (s, ``time.process_time``)
and the online time per cell at N = 6 (ms, median of 5). ``stored`` is the run's own
``interaction_gbm.skops`` (not refitted).

    OMP_NUM_THREADS=1 python experiments/selector_closure.py --results results \\
        --variant gbm:n_estimators=300,max_depth=3 --variant hgb:max_iter=200
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from safeinit.datasets.run_shards import read_dataset, states_and_goals  # noqa: E402
from safeinit.evaluation.statistics import mcnemar_exact  # noqa: E402
from safeinit.features.interaction import InteractionParams  # noqa: E402
from safeinit.models.base import train_val_split  # noqa: E402
from safeinit.evaluation.selector_tables import cell_choices, read_cell, selector_rows  # noqa: E402
from safeinit.selection.selectors import FeatureModelSelector, load_selector, timed_choice  # noqa: E402
from safeinit.core.seeding import STAGE_TRAINING, integer_seed  # noqa: E402
from safeinit.selection.registry import LEARNED_SELECTORS  # noqa: E402
from safeinit.reach.value_grid import load_value_grid  # noqa: E402

# after safeinit, which pins the CPU kernels of numpy and torch before they load
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402


def parse_variant(text):
    kind, _, rest = text.partition(":")
    params = {}
    for item in filter(None, rest.split(",")):
        key, value = item.split("=")
        params[key] = float(value) if "." in value or "e" in value else int(value)
    return kind, params


def make_model(kind, params, seed):
    if kind == "gbm":
        from sklearn.ensemble import GradientBoostingClassifier
        return GradientBoostingClassifier(random_state=seed, **params)
    if kind == "hgb":
        from sklearn.ensemble import HistGradientBoostingClassifier
        return HistGradientBoostingClassifier(random_state=seed, early_stopping=False, **params)
    raise ValueError(kind)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", default="results")
    parser.add_argument("--config", default="config.yaml")
    parser.add_argument("--settings", nargs="+", default=["v6_r4", "v5_r5"])
    parser.add_argument("--variant", action="append", default=[])
    parser.add_argument("--stored", action="store_true", help="also score the stored model")
    args = parser.parse_args()
    config = yaml.safe_load(Path(args.config).read_text())
    base = Path(args.results)
    section = config["selectors"]["interaction"]
    ns = [int(n) for n in config["n_vehicles"]]
    variants = ([("stored", None)] if args.stored else []) + [parse_variant(v) for v in args.variant]
    rows, cost = [], {}
    for setting in args.settings:
        s = config["settings"][setting]
        grid = load_value_grid(base / "value_grids" / f"{setting}.npz")
        params = InteractionParams.from_config(section, s["speed"], s["danger_radius"],
                                               max(config["safety"]["threshold"]))
        for n in ns:
            folder = base / "selectors" / setting / f"N{n}"
            paper = load_selector("paper_mlp", folder / "paper_mlp.pt",
                                  report_path=folder / "paper_mlp.json")
            df = read_dataset(sorted((base / "data" / setting / f"N{n}").glob("*.parquet")), n)
            states, goals = states_and_goals(df, n)
            y = df["label"].to_numpy(dtype=np.int64)
            seed = integer_seed(config["seed"], STAGE_TRAINING, setting, n,
                                100 + LEARNED_SELECTORS.index("interaction_gbm"))
            train_idx, _ = train_val_split(len(y), config["training"]["validation_fraction"],
                                           np.random.default_rng(seed))
            cells = [read_cell(base / "evaluation" / setting / f"N{n}" / f"fixed{f}.npz")
                     for f in range(n)]
            for label, (kind, hp) in zip([args_label(k, p) for k, p in variants], variants):
                if kind == "stored":
                    selector = load_selector("interaction_gbm", folder / "interaction_gbm.skops",
                                             report_path=folder / "interaction_gbm.json", grid=grid)
                    seconds = 0.0
                else:
                    selector = FeatureModelSelector("interaction_gbm", None,
                                                    {"map": "interaction", **params.__dict__},
                                                    grid=grid)
                    X = selector.features(states, goals)
                    started = time.process_time()
                    selector.model = make_model(kind, hp, seed).fit(X[train_idx], y[train_idx])
                    seconds = time.process_time() - started
                cost.setdefault(label, [0.0, []])[0] += seconds
                for f, cell in enumerate(cells):
                    choice, scores, online = timed_choice(selector, cell["candidates"],
                                                          cell["goals"], cell["fixed_mask"])
                    if n == max(ns):
                        cost[label][1].append(online)
                    paper_scores = paper.score(cell["candidates"], cell["goals"])
                    choices = cell_choices(cell, {"paper_mlp": paper_scores,
                                                  "interaction_gbm": scores}, None, [])
                    row = [r for r in selector_rows(setting, n, f, cell, choices, 0.95)
                           if r["selector"] == "interaction_gbm"][0]
                    rows.append({"variant": label, **row})
            print(f"{setting} N={n} done", flush=True)
    table = pd.DataFrame(rows)
    for label, group in table.groupby("variant", sort=False):
        per = group.groupby("setting", sort=False)["gap_closed"].mean()
        b, c = int(group["mcnemar_b"].sum()), int(group["mcnemar_c"].sum())
        print(f"{label}: closure " + ", ".join(f"{k} {v:.3f}" for k, v in per.items())
              + f", all cells {group['gap_closed'].mean():.3f}; p_s {group['p_s'].mean():.1f}%; "
              f"McNemar vs paper_mlp b={b} c={c} p={mcnemar_exact(b, c):.2g}; training CPU "
              f"{cost[label][0]:.1f} s; online N={max(ns)} median "
              f"{1000 * np.median(cost[label][1]):.2f} ms per cell")


def args_label(kind, params):
    return kind if params is None else kind + ":" + ",".join(f"{k}={v}" for k, v in params.items())


if __name__ == "__main__":
    main()
