# Learning curves (README "Learning curves and ablation"): paper_mlp, mlp and interaction_gbm
# trained on M = 1x, 3x, 10x, 30x data.runs[N] runs, scored on the default experiment's stored
# evaluation cells (results/evaluation: this variant changes no scenario, candidate, simulation,
# safety or evaluation key). One N (4: data.runs 5000, the cheapest; 30x = 150 000 runs per
# setting) keeps the run near 20 CPU-minutes; interaction_gbm stops at 3x (sklearn
# GradientBoostingClassifier, 300 trees: about 20 CPU-s per 5000 runs of N = 4, so 10x and 30x
# would add about 15 CPU-minutes per setting). Raise max_multiple when a cheaper estimator lands.
#   cp results/value_grids/*.npz into results/learning_curve/value_grids/ first (reuse), then
#   snakemake learning_curve --cores 2 --configfile config/learning_curve.yaml
base: ../config.yaml
output_dir: results/learning_curve
protocol_study: null
three_vehicle_check: null
l_sweep: null
learning_curve:
  selectors: [paper_mlp, mlp, interaction_gbm]   # the coordinator may add the Deep Sets selector
  multiples: [1, 3, 10, 30]
  n_vehicles: [4]
  max_multiple: {interaction_gbm: 3}
  cells: results                # the default experiment's evaluation cells
mlflow:
  tracking_uri: sqlite:///results/learning_curve/mlflow/mlflow.db
  experiment: safeinit-learning-curve
