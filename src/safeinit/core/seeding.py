"""Every random draw of the pipeline flows from the config seed through ``numpy.random.SeedSequence``.

A run's generator is keyed by ``(stage, setting id, N, run index, ...)``, so a run's draws (and a
shard's content, a range of run indices) never depend on how the work is split into shards or
spread over cores.
"""

import zlib

import numpy as np

STAGE_DATA = 1        # training-data simulations
STAGE_EVALUATION = 2  # evaluation runs
STAGE_TRAINING = 3    # model initialisation, data split
STAGE_THREE_VEHICLE = 4  # the three-vehicle check of the controller (three_vehicle.py)
STAGE_L_SWEEP = 5     # the random choice of the L sweep (l_sweep.py)
STAGE_SCENES = 6      # scene-grouped selector training data (scene_data.py)
#: the last spawn-key entry of a run's disturbance seed (sim.mismatch), apart from its draws
DISTURBANCE_STREAM = 0x6D69736D  # "mism"


def setting_id(name):
    """Stable 32-bit integer for a setting name (CRC-32 of its UTF-8 bytes)."""
    return zlib.crc32(str(name).encode("utf-8"))


def seed_sequence(seed, stage, setting, *key):
    """``SeedSequence(seed, spawn_key=(stage, setting_id(setting), *key))``."""
    return np.random.SeedSequence(int(seed), spawn_key=(int(stage), setting_id(setting),
                                                        *(int(k) for k in key)))


def run_generator(seed, stage, setting, n_vehicles, run_index, *extra):
    """The generator of one run: independent of every other run and of shard boundaries."""
    return np.random.Generator(np.random.PCG64(
        seed_sequence(seed, stage, setting, n_vehicles, run_index, *extra)))


def run_seed_value(seed, stage, setting, n_vehicles, run_index, *extra):
    """A 64-bit integer recorded beside each run, which identifies its seed sequence."""
    state = seed_sequence(seed, stage, setting, n_vehicles, run_index, *extra).generate_state(2, np.uint32)
    return int(state[0]) | (int(state[1]) << 32)


def integer_seed(seed, stage, setting, *key):
    """A 31-bit integer seed (for torch and scikit-learn ``random_state``)."""
    return int(seed_sequence(seed, stage, setting, *key).generate_state(1, np.uint32)[0] >> 1)


def disturbance_seeds(seed, stage, setting, n_vehicles, run_indices, draw=0):
    """The disturbance seed (uint64) of each run of ``run_indices``: the 64-bit integer of the
    seed sequence ``(seed, stage, setting, N, run index, DISTURBANCE_STREAM)``. It does not depend
    on the run's candidate or N_fixed, so every candidate of a run sees the same disturbance.

    ``draw`` > 0 gives the run's further, independent draws (key ``(..., DISTURBANCE_STREAM,
    draw)``): the fresh draws a Monte Carlo rollout simulates, never the draw 0 a run is scored
    on (``evaluation.robust_cells``)."""
    draw = int(draw)
    if draw < 0:
        raise ValueError(f"draw must be >= 0, got {draw}")
    extra = (DISTURBANCE_STREAM,) if draw == 0 else (DISTURBANCE_STREAM, draw)
    return np.array([run_seed_value(seed, stage, setting, n_vehicles, int(r), *extra)
                     for r in np.atleast_1d(run_indices)], dtype=np.uint64)
