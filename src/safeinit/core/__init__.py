"""Foundations every stage uses: atomic file I/O and checksums (``io``), seeds from the config seed
(``seeding``), the typed stage specs (``specs``), the pinned numerical kernels (``portable``) and
the import-graph code hashes and numba cache folder (``codedeps``).

Imports: no other safeinit subpackage.
"""

from safeinit.core.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "DataFileError": "io", "atomic_path": "io", "read_json": "io", "read_npz": "io",
    "write_json_atomic": "io",
    "seed_sequence": "seeding", "integer_seed": "seeding", "run_generator": "seeding",
    "read_schema": "schema", "with_defaults": "schema", "section_defaults": "schema",
    "GridSpec": "specs", "SimulationSpec": "specs", "ScenarioSpec": "specs",
    "FeatureSpec": "specs", "TrainingSpec": "specs", "EvaluationSpec": "specs",
    "ThreeVehicleCheckSpec": "specs", "CandidateSweepSpec": "specs", "SolverOptions": "specs",
    "SpecError": "specs", "canonical": "specs", "registered_model_name": "specs",
    "training_seed": "specs",
    "check_portable_kernels": "portable",
    "code_hash": "codedeps", "numba_cache_dir": "codedeps",
})
