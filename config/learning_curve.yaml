# Learning curves (README "Learning curves and ablation"): paper_mlp, mlp and interaction_gbm
# trained on M = multiple x data.runs[N] runs (nested prefixes: run seeds are per run index),
# set_net on the first multiple x selectors.scenes.runs[N] scenes (all L candidates of a scene
# simulated; the default's held-out scenes kept out), all scored on the default experiment's
# stored evaluation cells (results/evaluation: this variant changes no scenario, candidate,
# simulation, safety or evaluation key) and on the default's held-out scenes (within-scene top-1).
# Budget: one N (4: data.runs 5000, the cheapest), M = 1x, 3x, 10x, 30x for the three run-trained
# selectors (with the histogram-boosting interaction_gbm a fit on 120 000 runs takes seconds),
# 1x, 3x, 10x for set_net (10x: 20 000 scenes, 200 000 simulations).
#   mkdir -p results/learning_curve/value_grids && cp results/value_grids/*.npz results/learning_curve/value_grids/
#   snakemake learning_curve --cores 2 --configfile config/learning_curve.yaml
base: config.yaml
output_dir: results/learning_curve
protocol_study: null
three_vehicle_check: null
l_sweep: null
learning_curve:
  selectors: [paper_mlp, mlp, interaction_gbm, set_net]
  multiples: [1, 3, 10, 30]
  n_vehicles: [4]
  max_multiple: {set_net: 10}
  cells: results                # the default experiment's evaluation cells
selectors:                      # set_net's curve is over its scenes alone (the x axis counts scenes)
  set_net: {training_runs: false, augment: []}
mlflow:
  tracking_uri: sqlite:///results/learning_curve/mlflow/mlflow.db
  experiment: safeinit-learning-curve
any_n: null                     # set_net_any belongs to the default experiment and large_n
