# The full experiment of config.yaml for N = 4..10 vehicles in both settings (beyond the paper's
# N <= 6). Nominal start radius 10 + 2 (N - 3) as before (scenario.* unchanged); data and
# evaluation sizes as for N = 6; the MLP's hidden units continue the paper's 10/15/20 for
# N = 4/5/6 by +5 per vehicle.
#   snakemake --cores 2 --configfile config/large_n.yaml
base: config.yaml
output_dir: results/large_n
n_vehicles: [4, 5, 6, 7, 8, 9, 10]
data:
  runs: {"4": 5000, "5": 10000, "6": 10000, "7": 10000, "8": 10000, "9": 10000, "10": 10000}
training:
  mlp:
    hidden_units: {"4": 10, "5": 15, "6": 20, "7": 25, "8": 30, "9": 35, "10": 40}
three_vehicle_check: null       # the same controller as config.yaml: its check is that table
protocol_study: null            # the study compares protocols on the default experiment
l_sweep: null                   # the L sweep belongs to the default experiment (N <= 6)
selectors: null                 # the selector comparison belongs to the default experiment
any_n:                          # set_net_any on N = 3..8, judged at N = 4..10 and zero-shot at 11, 12
  train_n: [3, 4, 5, 6, 7, 8]
  scenes: 2000
  zero_shot_n: [11, 12]
  compare: [mlp]                # the paper's network of every N (its evaluation cells' chooser)
  training_runs: true           # the training shards of N = 4..8 (N = 3 has none: not in n_vehicles)
  augment: [mirror]
  epochs: 16
mlflow:
  tracking_uri: sqlite:///results/large_n/mlflow/mlflow.db
  experiment: safeinit-large-n
