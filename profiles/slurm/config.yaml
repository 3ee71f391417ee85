# SLURM workflow profile (snakemake-executor-plugin-slurm 2.8.0, pinned in environment.txt).
# Use:  snakemake --workflow-profile profiles/slurm
# Every rule reads and writes files only (no shared mutable state); the MLflow-writing and
# aggregation rules (mlflow_store, track_setting, tables) are localrules and
# run on the submitting node. All paths must be on a filesystem shared by the nodes; keep
# mlflow.tracking_uri on the submitting node's local disk (sqlite must not live on NFS).
executor: slurm
jobs: 64
latency-wait: 60
rerun-incomplete: true
retries: 1
default-resources:
  slurm_partition: "normal"      # set to your cluster's partition
  slurm_account: ""              # set to your account if the cluster needs one
  runtime: 60                    # minutes per job
  mem_mb: 4000
  cpus_per_task: 2
set-threads:
  value_grid: 8
  data_shard: 4
  evaluate_cell: 4
set-resources:
  value_grid:
    mem_mb: 8000
    cpus_per_task: 8
  data_shard:
    cpus_per_task: 4
  evaluate_cell:
    cpus_per_task: 4
