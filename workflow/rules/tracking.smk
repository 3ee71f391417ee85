# MLflow: one logging job per setting records every training run (with its registered model
# version) and every evaluation run of that setting. The store is created before by
# `mlflow_store` (training.smk), so no two processes ever create it; both are local rules. A
# rerun finds the runs it logged before by their key (tracking.run_key) and adds none.

TRACKED_MODELS = tuple(config["training"]["models"])


localrules:
    track_setting,


rule track_setting:
    input:
        unpack(tracked_selector_inputs),
        store=rules.mlflow_store.output.marker,
        models=lambda w: [model_file(w.setting, n, m) for n in NS for m in TRACKED_MODELS],
        reports=lambda w: [f"{OUT}/models/{w.setting}/N{n}/{m}.json" for n in NS
                           for m in TRACKED_MODELS],
        cells=lambda w: [cell_file(w.setting, n, f) for n, f in cells(w.setting)],
        tables=rules.tables.output,
        figures=lambda w: [p for p in figure_targets() if p.startswith(f"{OUT}/figures/{w.setting}/")],
        # the training data, for the digest of each run's dataset input
        shards=lambda w: [s for n in NS for s in shard_files(w.setting, n)],
        scenes=lambda w: [s for n in NS for s in scene_files(w.setting, n)] if SELECTORS_ON else [],
        selector_figures=[f"{OUT}/figures/selector_closure.png"] if SELECTORS_ON else [],
    output:
        training=[f"{OUT}/models/{{setting}}/N{n}/{m}.mlflow.json" for n in NS
                  for m in TRACKED_MODELS],
        evaluation=[f"{OUT}/evaluation/{{setting}}/N{n}/mlflow.json" for n in NS],
        selector_training=[f"{OUT}/selectors/{{setting}}/N{n}/{s}.mlflow.json" for n in NS
                           for s in TRACKED_SELECTORS],
        selector_evaluation=([f"{OUT}/selectors/{{setting}}/mlflow.json"] if SELECTORS_ON else []),
    log:
        f"{OUT}/logs/track_setting/{{setting}}.log",
    benchmark:
        f"{OUT}/benchmarks/track_setting/{{setting}}.tsv"
    params:
        tracking_uri=config["mlflow"]["tracking_uri"],
        experiment=config["mlflow"]["experiment"],
        output_dir=output_folder,
        n_vehicles=NS,
        models=list(TRACKED_MODELS),
        chooser=config["evaluation"]["model"],
        setting_values=lambda w: setting_params(w.setting),
        grid=lambda w: grid_params(w.setting),
        heading_encoding=config["features"]["heading_encoding"],
        evaluation=canonical(config["evaluation"]),
        logged=lambda w: canonical({f"N{n}": {m: {
            "setting": w.setting, "n_vehicles": n, "model": m,
            "seed": config["seed"], **setting_params(w.setting),
            "training": training_params(m, n),
            "features": config["features"], "data": {"runs": config["data"]["runs"][str(n)]},
            "simulation": simulation_params(w.setting), "value_grid": grid_params(w.setting),
            "scenario": config["scenario"], "candidates": config["candidates"]}
            for m in TRACKED_MODELS} for n in NS}),
        selectors=canonical({"learned": SELECTORS["learned"], "trained": TRACKED_SELECTORS,
                             "reference": REFERENCE_SELECTOR}) if SELECTORS_ON else None,
        selectors_logged=lambda w: canonical({f"N{n}": {s: {
            "setting": w.setting, "n_vehicles": n, "selector": s, "seed": config["seed"],
            **setting_params(w.setting), **SelectorSpec.from_config(s, config, n).to_params()}
            for s in TRACKED_SELECTORS} for n in NS}),
        code=script_code("track_setting.py"),
    conda:
        CONDA_ENV
    script:
        "../scripts/track_setting.py"
