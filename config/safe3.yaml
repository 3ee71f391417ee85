# The full experiment of config.yaml with the controller variant that passes the three-vehicle
# check (tables/three_vehicle_check.csv, README "Three-vehicle check"): two safety levels
# (1.5, 3.0) settle the avoider's orientation before the pair reaches the threshold, and
# prefer_positive_avoider keeps the directed 3-cycle of a triangle from handing a pair to an
# avoider whose own value is already <= 0. 0 violating runs in >= 10 000 eligible hard
# three-vehicle runs per setting on the 101^3 grids.
#   snakemake --cores 2 --configfile config/safe3.yaml
base: config.yaml
output_dir: results/safe3
safety:
  threshold: [1.5, 3.0]
  prefer_positive_avoider: true
protocol_study: null            # the study is the default experiment's (it compares protocols)
three_vehicle_check: null       # config.yaml's check covers every controller variant
l_sweep: null                   # the L sweep belongs to the default experiment
selectors: null                 # the selector comparison belongs to the default experiment
mlflow:
  tracking_uri: sqlite:///results/safe3/mlflow/mlflow.db
  experiment: safeinit-safe3
any_n: null                     # set_net_any belongs to the default experiment and large_n
