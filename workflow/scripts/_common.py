"""Helpers for the thin rule scripts: logging to the rule's log file."""

import logging
import sys
import time
from pathlib import Path

import psutil


def rule_logger(snakemake, name):
    """A logger writing to the rule's ``log[0]`` (and stderr), so progress shows in its log."""
    log_path = Path(snakemake.log[0])
    log_path.parent.mkdir(parents=True, exist_ok=True)
    logger = logging.getLogger(name)
    logger.setLevel(logging.INFO)
    logger.handlers.clear()
    fmt = logging.Formatter("%(asctime)s %(name)s: %(message)s", "%H:%M:%S")
    for handler in (logging.FileHandler(log_path, mode="w"), logging.StreamHandler(sys.stderr)):
        handler.setFormatter(fmt)
        logger.addHandler(handler)
    return logger


def run_logged(snakemake, name, body):
    """Run ``body(logger)``; log any exception (with its message naming the file) and re-raise.

    After ``body``, the job's record goes into the output folder's manifest
    (:func:`record_job`). The last line of a successful job's log says how long its process took
    to reach ``body`` (interpreter start, imports, Snakemake's script preamble), how long ``body``
    ran and how long the manifest took (s); the start-up share of ``tools/pipeline.py`` comes from
    it.
    """
    from safeinit.core.portable import check_portable_kernels

    reached = time.time()
    logger = rule_logger(snakemake, name)
    try:
        check_portable_kernels()  # before any work: a job on other kernels gives other bits
        body(logger)
        recorded = time.time()
        record_job(snakemake)
    except Exception as exc:
        logger.error("%s: %s", type(exc).__name__, exc)
        raise
    logger.info("timing: start-up %.3f s, body %.3f s, manifest %.3f s",
                reached - psutil.Process().create_time(), recorded - reached,
                time.time() - recorded)


def record_job(snakemake):
    """Write the finished job's record (rule, wildcards, inputs, outputs with their SHA-256; the
    MLflow store of a rule with a ``tracking_uri`` param) into the manifest of the output folder
    (safeinit.core.manifest), which ``python -m safeinit.pipeline.verify`` checks and repairs."""
    from safeinit.core.manifest import write_job_manifest

    write_job_manifest(snakemake.config["output_dir"], snakemake.rule, snakemake.wildcards,
                       inputs=list(snakemake.input), outputs=list(snakemake.output),
                       tracking_uri=getattr(snakemake.params, "tracking_uri", None))


def simulation_setup(snakemake):
    """``(grid, sim, scenario)`` of a rule whose params hold the specs ``grid``, ``simulation``
    (and ``scenario``, safeinit.core.specs): the setting's value grid checked against its GridSpec,
    the SimulationParams, and the ScenarioParams (None when the rule has no ``scenario``)."""
    from safeinit.sim.scenarios import ScenarioParams
    from safeinit.sim.simulator import SimulationParams
    from safeinit.core.specs import GridSpec, ScenarioSpec, SimulationSpec
    from safeinit.reach.value_grid import load_value_grid

    p = snakemake.params
    grid = load_value_grid(snakemake.input.grid, expected=GridSpec.from_params(p.grid))
    sim = SimulationParams.from_spec(SimulationSpec.from_params(p.simulation))
    scenario = (ScenarioParams.from_spec(ScenarioSpec.from_params(p.scenario))
                if hasattr(p, "scenario") else None)
    return grid, sim, scenario
