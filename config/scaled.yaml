# Data scale as the knob a cluster user turns: the experiment of config.yaml with 10x the scene
# data per N (selectors.scenes.runs), on which set_net_any and the per-N scene selectors train.
# Meant for the SLURM profile (docs/operations.md, "Cluster runs"):
#   snakemake --workflow-profile profiles/slurm --configfile config/scaled.yaml
# On 2 cores, set_net_any alone at 3x (docs/studies.md, "One selector for any N"):
#   snakemake --cores 2 --configfile config/scaled.yaml \
#     --config 'selectors={scenes: {runs: {"4": 6000, "5": 6000, "6": 6000}}}' 'any_n={compare: []}' \
#     -- results/scaled/tables/v6_r4_any_n.csv results/scaled/tables/v5_r5_any_n.csv
base: config.yaml
output_dir: results/scaled
selectors:
  scenes: {runs: {"4": 20000, "5": 20000, "6": 20000}}
mlflow:
  tracking_uri: sqlite:///results/scaled/mlflow/mlflow.db
  experiment: safeinit-scaled
