# Learning curves (safeinit.studies.learning_curve; README "Learning curves and ablation"): selectors
# trained on the first M = multiple x data.runs[N] runs of one larger data set (run seeds are per
# run index, so the shards and subsets nest), scored on stored evaluation cells. Active only when
# the config has a learning_curve section (config/learning_curve.yaml); target: learning_curve.
from safeinit.studies import learning_curve as _lc

try:
    LEARNING_CURVE = _lc.curve_settings(config)
except ValueError as _error:
    sys.exit(f"Invalid configuration: {_error}")

if LEARNING_CURVE:
    _LC_PER = config["data"]["runs_per_shard"]
    _LC_CELLS = LEARNING_CURVE.get("cells") or OUT
    _LC_CAP = LEARNING_CURVE.get("max_multiple") or {}
    _LC_POINTS = [(n, name, m) for n in LEARNING_CURVE["n_vehicles"]
                  for name in LEARNING_CURVE["selectors"] for m in LEARNING_CURVE["multiples"]
                  if m <= _LC_CAP.get(name, m)]
    _LC_TOTAL = {n: max(m for n2, _, m in _LC_POINTS if n2 == n) * config["data"]["runs"][str(n)]
                 for n in LEARNING_CURVE["n_vehicles"]}
    # scene data: the held-out scenes of every point (the default's first scenes.runs[N]) and the
    # training scenes of the scene-data selectors (set_net), nested prefixes as the runs are
    _LC_SCENES = SELECTORS["scenes"]
    _LC_SCENE_BASE = {n: _LC_SCENES["runs"][str(n)] for n in LEARNING_CURVE["n_vehicles"]}
    _LC_SCENE_TOTAL = {n: max([1] + [m for n2, name, m in _LC_POINTS if n2 == n
                                     and selector_kind(name).data == "scenes"]) * _LC_SCENE_BASE[n]
                       for n in LEARNING_CURVE["n_vehicles"]}

    rule learning_curve:
        input:
            [f"{OUT}/tables/{s}_learning_curve.csv" for s in SETTINGS],
            [f"{OUT}/figures/{s}/learning_curve.png" for s in SETTINGS],

    rule learning_curve_shard:
        input:
            grid=f"{OUT}/value_grids/{{setting}}.npz",
        output:
            shard=f"{OUT}/curve_data/{{setting}}/N{{n}}/shard{{shard}}.parquet",
        log:
            f"{OUT}/logs/curve_data/{{setting}}/N{{n}}/shard{{shard}}.log",
        benchmark:
            f"{OUT}/benchmarks/curve_data/{{setting}}/N{{n}}/shard{{shard}}.tsv"
        params:
            seed=config["seed"],
            runs=lambda w: list(_lc.shard_ranges(_LC_TOTAL[int(w.n)], _LC_PER)[int(w.shard)]),
            simulation=lambda w: simulation_params(w.setting),
            scenario=training_scenario_params(),  # data_shard's: nested prefixes of its shards
            grid=lambda w: grid_params(w.setting),
            code=script_code("data_shard.py"),
        threads: config["simulation"]["threads"]
        conda:
            CONDA_ENV
        script:
            "../scripts/data_shard.py"

    rule learning_curve_scene_shard:
        input:
            grid=f"{OUT}/value_grids/{{setting}}.npz",
        output:
            shard=f"{OUT}/curve_scenes/{{setting}}/N{{n}}/scenes{{shard}}.npz",
        log:
            f"{OUT}/logs/curve_scenes/{{setting}}/N{{n}}/scenes{{shard}}.log",
        benchmark:
            f"{OUT}/benchmarks/curve_scenes/{{setting}}/N{{n}}/scenes{{shard}}.tsv"
        params:
            seed=config["seed"],
            scenes=lambda w: list(_lc.shard_ranges(_LC_SCENE_TOTAL[int(w.n)],
                                                   _LC_SCENES["runs_per_shard"])[int(w.shard)]),
            n_candidates=config["evaluation"]["n_candidates"],
            simulation=lambda w: simulation_params(w.setting),
            scenario=scenario_params(),  # scene_shard's: the default's scenes are the first ones
            grid=lambda w: grid_params(w.setting),
            code=script_code("scene_shard.py"),
        threads: config["simulation"]["threads"]
        conda:
            CONDA_ENV
        script:
            "../scripts/scene_shard.py"

    rule learning_curve_point:
        input:
            shards=curve_run_shards,
            scenes=curve_scene_files,
            grid=f"{OUT}/value_grids/{{setting}}.npz",
            cells=lambda w: [f"{_LC_CELLS}/evaluation/{w.setting}/N{w.n}/fixed{f}.npz"
                             for f in range(int(w.n))],
        output:
            point=f"{OUT}/learning_curve/{{setting}}/N{{n}}/{{selector}}_x{{multiple}}.json",
        log:
            f"{OUT}/logs/learning_curve/{{setting}}/N{{n}}/{{selector}}_x{{multiple}}.log",
        benchmark:
            f"{OUT}/benchmarks/learning_curve/{{setting}}/N{{n}}/{{selector}}_x{{multiple}}.tsv"
        wildcard_constraints:
            selector=r"[a-z_0-9]+",
            multiple=r"\d+",
        params:
            seed=config["seed"],
            setting=lambda w: setting_params(w.setting),
            runs=lambda w: int(w.multiple) * (_LC_SCENE_BASE[int(w.n)]
                                              if selector_kind(w.selector).data == "scenes"
                                              else config["data"]["runs"][w.n]),
            scene_base=lambda w: _LC_SCENE_BASE[int(w.n)],
            config=canonical({k: config[k] for k in ("training", "features", "selectors", "safety")}),
            code=script_code("learning_curve_point.py"),
        threads: config["training"]["mlp"]["torch_threads"]
        conda:
            CONDA_ENV
        script:
            "../scripts/learning_curve_point.py"

    rule learning_curve_table:
        input:
            points=lambda w: [f"{OUT}/learning_curve/{w.setting}/N{n}/{name}_x{m}.json"
                              for n, name, m in _LC_POINTS],
        output:
            table=f"{OUT}/tables/{{setting}}_learning_curve.csv",
            figure=f"{OUT}/figures/{{setting}}/learning_curve.png",
        log:
            f"{OUT}/logs/learning_curve/{{setting}}_table.log",
        benchmark:
            f"{OUT}/benchmarks/learning_curve/{{setting}}_table.tsv"
        params:
            code=script_code("learning_curve_table.py"),
        threads: 1
        conda:
            CONDA_ENV
        script:
            "../scripts/learning_curve_table.py"
