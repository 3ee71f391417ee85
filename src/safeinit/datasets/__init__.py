"""Training data: run shards of simulations labelled by success (``run_shards``), scene shards of
all candidates of a scene (``scene_shards``) and symmetry augmentation (``augmentation``).

Imports: ``core``, ``reach``, ``sim``.
"""

from safeinit.core.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "ShardTask": "run_shards", "generate_shard": "run_shards", "read_shard": "run_shards",
    "write_shard": "run_shards", "read_dataset": "run_shards", "states_and_goals": "run_shards",
    "labelled_runs": "run_shards",
    "generate_scene_shard": "scene_shards", "read_scene_shard": "scene_shards",
    "write_scene_shard": "scene_shards", "read_scenes": "scene_shards",
    "augment": "augmentation",
})
