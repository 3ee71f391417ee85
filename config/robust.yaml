# Selectors under model mismatch (docs/method.md, "Selectors under uncertainty"): the experiment of
# config.yaml with the three-vehicle-safe controller (config/safe3.yaml's two safety levels and
# prefer_positive_avoider), then every evaluation cell simulated again in the worlds none, low,
# medium and high (docs/method.md, "Model mismatch"), the learned selectors trained there and
# nominally, nominal and Monte Carlo rollout, a robust value grid per setting (solved for low's
# turn-rate bound), the three-vehicle check per level and grid. Tables under results/robust/tables.
#   snakemake --cores 2 --configfile config/robust.yaml
base: config.yaml
output_dir: results/robust
safety:
  threshold: [1.5, 3.0]
  prefer_positive_avoider: true
training:
  models: [mlp]                 # the evaluation's model; the baselines belong to config.yaml
selectors:
  learned: [paper_mlp, interaction_gbm, set_net]
robust:
  levels: [none, low, medium, high]
  grid_level: low               # the robust grid: d_max = 0.1 w_max on both cars (medium's 0.25 does not converge at 101^3, docs/method.md 15)
  mc_draws: 8                   # mc_rollout_8, the expensive reference
  learned: [paper_mlp, interaction_gbm, set_net]
  hybrid_base: set_net
  hybrid_k: [2, 3]
mlflow:
  tracking_uri: sqlite:///results/robust/mlflow/mlflow.db
  experiment: safeinit-robust
any_n: null                     # set_net_any belongs to the default experiment and large_n
