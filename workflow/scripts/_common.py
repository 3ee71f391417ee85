"""Helpers for the thin rule scripts: logging to the rule's log file."""

import logging
import sys
from pathlib import Path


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
    """Run ``body(logger)``; log any exception (with its message naming the file) and re-raise."""
    logger = rule_logger(snakemake, name)
    try:
        body(logger)
    except Exception as exc:
        logger.error("%s: %s", type(exc).__name__, exc)
        raise
