# The full experiment of config.yaml with `safety.prefer_positive_avoider: true` (docs/method.md section 3):
# right after coverage, the integer program prefers avoiders whose value against their partner is
# still positive. It removes most of the three-vehicle residue and raises success well above the
# paper's random-choice regime, so it is a variant, not the default.
#   snakemake --cores 2 --configfile config/prefer_positive.yaml
base: config.yaml
output_dir: results/prefer_positive
safety:
  prefer_positive_avoider: true
protocol_study: null            # the study is the default experiment's (it compares protocols)
three_vehicle_check: null       # config.yaml's check covers every controller variant
l_sweep: null                   # the L sweep belongs to the default experiment
selectors: null                 # the selector comparison belongs to the default experiment
mlflow:
  tracking_uri: sqlite:///results/prefer_positive/mlflow/mlflow.db
  experiment: safeinit-prefer-positive
any_n: null                     # set_net_any belongs to the default experiment and large_n
