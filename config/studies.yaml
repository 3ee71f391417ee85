# The default experiment (config.yaml) plus the three studies beyond the paper's experiment:
#   snakemake --cores 2 --configfile config/studies.yaml
# builds everything (the default run's outputs and the studies' tables and figures). It writes to
# the same output_dir (results/) and MLflow store as config.yaml and shares every other key, so it
# reuses the default run's grids, data, models and evaluation cells: after `snakemake --cores 2`
# it runs only the study jobs. The values below are the schema's defaults of the sections' keys
# (tests/pipeline/test_config.py checks it); config.yaml leaves the sections null (off).
base: config.yaml

protocol_study:                 # expected-random p_s per reading beside the paper's random rows
  n_runs: 1000                  # runs per cell and reading (L candidates each, no model)
  protocols: [region, jittered, box_jitter]

three_vehicle_check:            # the controller's three-vehicle guarantee (tables/three_vehicle_check.csv)
  runs: 32000                   # hard three-vehicle runs per setting: 35-40% are eligible (>= 10 000)
  start_value_above: 1.5        # eligible: every pairwise V above this at t = 0 (m)
  confidence: 0.95              # one-sided Clopper-Pearson upper bound on the violation rate
  variants:                     # each overrides safety.* and optionally simulation.dt
    default: {description: "the configured controller"}
    prefer_positive:
      description: "prefer avoiders with V > 0 against their partner"
      safety: {prefer_positive_avoider: true}
    levels:
      description: "safety levels (1.5, 3.0)"
      safety: {threshold: [1.5, 3.0]}
    levels_prefer_positive:
      description: "safety levels (1.5, 3.0) and prefer_positive_avoider"
      safety: {threshold: [1.5, 3.0], prefer_positive_avoider: true}
    dt_005_prefer_positive:
      description: "time step 0.05 s and prefer_positive_avoider"
      safety: {prefer_positive_avoider: true}
      simulation: {dt: 0.05}

l_sweep:                        # p_s against the number of candidates L (tables/<setting>_l_sweep.csv)
  sizes: [1, 2, 5, 10, 20, 50]  # the largest is simulated per cell; smaller L are its prefixes
  n_runs: 200                   # runs per (setting, N, N_fixed) cell
