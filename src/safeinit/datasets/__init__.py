"""Training data: run shards of simulations labelled by success (``run_shards``), scene shards of
all candidates of a scene (``scene_shards``) and symmetry augmentation (``augmentation``).

Imports: ``core``, ``reach``, ``sim``.
"""
