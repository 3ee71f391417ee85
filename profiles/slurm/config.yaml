# SLURM workflow profile (snakemake-executor-plugin-slurm 2.8.0, pinned in environment.txt).
# Use:  snakemake --workflow-profile profiles/slurm [--configfile ...]
# README "Cluster runs (SLURM)" says what to set for your cluster; tests/workflow/test_slurm.py runs the
# CI configuration through this file unchanged on a one-node SLURM 22.05 without accounting.
#
# Threads: each rule's `threads:` comes from the config (value_grid.threads, simulation.threads,
# training.mlp.torch_threads), and the plugin asks SLURM for --cpus-per-task = threads. So this
# file sets neither set-threads nor cpus_per_task: the config is the one source of truth.
#
# Local jobs: the MLflow-writing rules (mlflow_store, track_*), the tables and the figures are
# `localrules:` and run on the submitting node; the compute rules (value grids, data shards,
# training, evaluation cells, the protocol study's parts, the checks, the selectors) are submitted.
#
# No `retries:`: a failed compute job is rerun by running the same command again (finished
# outputs are kept), while an automatic retry of an MLflow logging job would log a second run and
# register a second model version for the same model.
executor: slurm
jobs: 64
latency-wait: 60
rerun-incomplete: true
# Job states from squeue: works with and without accounting (slurmdbd). With accounting, sacct
# is also fine; without it the plugin's default (sacct, whenever the binary exists) never sees a
# job finish and the run hangs silently. squeue needs MinJobAge >= ~60 s (default 300 s).
slurm-status-command: squeue
slurm-init-seconds-before-status-checks: 10   # first status check after 10 s (default 40 s)
default-resources:
  slurm_partition: "normal"   # set to your cluster's partition (sinfo lists them)
  # slurm_account: "myaccount"  # set where the cluster requires one; omitted, the plugin guesses
  runtime: 60                 # minutes per job
  mem_mb: 2000
set-resources:
  value_grid:
    mem_mb: 4000
